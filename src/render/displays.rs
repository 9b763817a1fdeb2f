//! Presets of the common light-field displays: their quilt layout and resolution (as the
//! vendor publishes them for real-time rendering), the shape of a view, and the view cone the
//! views spread over. Every value can be overridden by the rig's own keys.

use serde::Serialize;

/// One display's preset.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Display {
    pub name: &'static str,
    /// Quilt columns and rows; the display's views are columns x rows, one horizontal row.
    pub quilt: [u32; 2],
    /// The quilt's width and height in pixels (tiles are its whole division by the layout).
    pub quilt_px: [u32; 2],
    /// Width / height of the display, which is each view's field (tiles may be stretched).
    pub aspect: f32,
    /// Degrees the views spread over.
    pub view_cone_deg: f32,
}

impl Display {
    /// The views of the display.
    pub fn views(&self) -> u32 {
        self.quilt[0] * self.quilt[1]
    }

    /// The width and height of one tile of the quilt: a view's pixels.
    pub fn tile(&self) -> [u32; 2] {
        [
            self.quilt_px[0] / self.quilt[0],
            self.quilt_px[1] / self.quilt[1],
        ]
    }
}

/// Looking Glass displays. The view cone is 40 degrees for all of them, the middle of the
/// 35-40 degrees these displays spread their views over.
pub const DISPLAYS: &[Display] = &[
    Display {
        name: "looking-glass-portrait",
        quilt: [8, 6],
        quilt_px: [3360, 3360],
        aspect: 0.75,
        view_cone_deg: 40.0,
    },
    Display {
        name: "looking-glass-go",
        quilt: [11, 6],
        quilt_px: [4092, 4092],
        aspect: 0.5625,
        view_cone_deg: 40.0,
    },
    Display {
        name: "looking-glass-16",
        quilt: [7, 7],
        quilt_px: [5999, 5999],
        aspect: 16.0 / 9.0,
        view_cone_deg: 40.0,
    },
    Display {
        name: "looking-glass-32",
        quilt: [7, 7],
        quilt_px: [8192, 8192],
        aspect: 16.0 / 9.0,
        view_cone_deg: 40.0,
    },
    Display {
        name: "looking-glass-16-gen2",
        quilt: [5, 9],
        quilt_px: [4096, 4096],
        aspect: 16.0 / 9.0,
        view_cone_deg: 40.0,
    },
    Display {
        name: "looking-glass-32-gen2",
        quilt: [5, 9],
        quilt_px: [8192, 8192],
        aspect: 16.0 / 9.0,
        view_cone_deg: 40.0,
    },
    Display {
        name: "looking-glass-65",
        quilt: [8, 9],
        quilt_px: [8192, 8192],
        aspect: 16.0 / 9.0,
        view_cone_deg: 40.0,
    },
];

/// The preset called `name`, or an error listing the known ones.
pub fn display(name: &str) -> Result<&'static Display, String> {
    DISPLAYS.iter().find(|d| d.name == name).ok_or_else(|| {
        let names: Vec<&str> = DISPLAYS.iter().map(|d| d.name).collect();
        format!(
            "unknown display {name:?}: the presets are {}",
            names.join(", ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_fit_a_rig_and_their_tiles_fill_the_quilt() {
        for d in DISPLAYS {
            let [tw, th] = d.tile();
            assert!(
                d.views() as usize <= super::super::rig::MAX_RIG_VIEWS,
                "{}",
                d.name
            );
            assert!(tw > 0 && th > 0 && tw <= 8192 && th <= 8192, "{}", d.name);
            assert!(d.quilt_px[0] - tw * d.quilt[0] < d.quilt[0], "{}", d.name);
            assert!(d.quilt_px[1] - th * d.quilt[1] < d.quilt[1], "{}", d.name);
        }
        assert_eq!(
            display("looking-glass-portrait").unwrap().tile(),
            [420, 560]
        );
        let e = display("holo-9000").unwrap_err();
        assert!(
            e.contains("holo-9000") && e.contains("looking-glass-go"),
            "{e}"
        );
    }
}
