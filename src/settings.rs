//! Every setting lfsn takes from its environment, in one table with one parser and one warning
//! behaviour. Only the edges read the environment (the command, the benches, the tests'
//! harness: [`Settings::from_env`]); the engine, the device layer, the networks and the C ABI
//! take a [`Settings`] value, and a C host passes its settings as text ([`Settings::parse`]).

use std::path::PathBuf;

use serde::Serialize;

use crate::gpu::{DevicePreference, Validation};

/// One row of the settings table (the README and `lfsn info` print it).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SettingInfo {
    pub name: &'static str,
    pub values: &'static str,
    pub default: &'static str,
    pub effect: &'static str,
}

/// Every setting, in the order the README lists them.
pub const SETTINGS: &[SettingInfo] = &[
    SettingInfo {
        name: "LFSN_DEVICE",
        values: "a device index, or part of its name",
        default: "discrete GPU, then integrated, then CPU drivers",
        effect: "which Vulkan device runs the engine",
    },
    SettingInfo {
        name: "LFSN_VALIDATION",
        values: "1 (or on, true), sync, 0 (or off, false)",
        default: "off",
        effect: "load the Khronos validation layer (sync: with synchronization validation); a message is an error",
    },
    SettingInfo {
        name: "LFSN_PIPELINE_CACHE",
        values: "a directory, or off",
        default: "$XDG_CACHE_HOME/lfsn, else ~/.cache/lfsn (the C ABI: off)",
        effect: "where compiled pipelines are kept between runs",
    },
    SettingInfo {
        name: "LFSN_DATA_DIR",
        values: "a directory",
        default: "../shared/data",
        effect: "where the built-in MNI scenes find mni152_t1_1mm.nii.gz",
    },
    SettingInfo {
        name: "LFSN_FONT",
        values: "a .ttf file",
        default: "DejaVu Sans from the system",
        effect: "the font of the plots' text",
    },
    SettingInfo {
        name: "LFSN_CONV_LOCAL",
        values: "X,Y, each 1-64",
        default: "8,4 on CPU drivers, 16,8 on GPUs",
        effect: "the direct convolution's workgroup, in blocks of 4 x 2 pixels",
    },
    SettingInfo {
        name: "LFSN_WINOGRAD",
        values: "off, or a tile count",
        default: "16",
        effect: "the smallest layer (in 4 x 4 tiles) that runs Winograd instead of direct convolution",
    },
    SettingInfo {
        name: "LFSN_WINOGRAD_TILE",
        values: "4, 6, both",
        default: "4 on CPU drivers, both on GPUs",
        effect: "the Winograd variants: F(4x4, 3x3), F(6x6, 3x3), or both by work",
    },
    SettingInfo {
        name: "LFSN_WINOGRAD_LANE_CHANNELS",
        values: "1, 2",
        default: "2 on CPU drivers, 1 on GPUs",
        effect: "channels per lane in the Winograd transforms",
    },
];

/// Which Winograd variants the networks may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WinogradTiles {
    F4,
    F6,
    Both,
}

/// What the settings change in the networks' tuning; None keeps the device's default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct TuningOverrides {
    pub conv_local: Option<[u32; 2]>,
    /// Some(None): Winograd off.
    pub winograd_min_tiles: Option<Option<usize>>,
    pub winograd_tiles: Option<WinogradTiles>,
    pub winograd_channel_pairs: Option<bool>,
}

/// The settings in force.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Settings {
    /// None: the default choice.
    pub device: Option<String>,
    pub validation: Validation,
    /// None: no cache on disk.
    pub pipeline_cache: Option<PathBuf>,
    pub data_dir: PathBuf,
    /// None: the system's DejaVu Sans.
    pub font: Option<PathBuf>,
    pub tuning: TuningOverrides,
}

impl Default for Settings {
    /// Nothing set: the defaults of the table, without a pipeline cache on disk (a default
    /// directory is the environment's to say).
    fn default() -> Self {
        Settings {
            device: None,
            validation: Validation::Off,
            pipeline_cache: None,
            data_dir: PathBuf::from("../shared/data"),
            font: None,
            tuning: TuningOverrides::default(),
        }
    }
}

impl Settings {
    /// The settings of this process's environment, and a warning for each value that is not
    /// one the table allows (that setting keeps its default).
    pub fn from_env() -> (Settings, Vec<String>) {
        let (mut settings, warnings) = Self::from_lookup(|name| std::env::var(name).ok());
        if std::env::var("LFSN_PIPELINE_CACHE").is_err() {
            settings.pipeline_cache = default_cache_dir(|name| std::env::var(name).ok());
        }
        (settings, warnings)
    }

    /// The settings of `NAME=VALUE` lines (blank lines and `#` comments allowed), as a C host
    /// gives them; an unknown name or a bad value is an error.
    pub fn parse(text: &str) -> Result<Settings, String> {
        let mut pairs = Vec::new();
        for line in text.lines().map(str::trim) {
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (name, value) = line
                .split_once('=')
                .ok_or_else(|| format!("{line:?} is not NAME=VALUE"))?;
            let name = name.trim();
            if !SETTINGS.iter().any(|s| s.name == name) {
                return Err(format!(
                    "{name} is not a setting; settings: {}",
                    SETTINGS
                        .iter()
                        .map(|s| s.name)
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
            pairs.push((name.to_string(), value.trim().to_string()));
        }
        let lookup = |name: &str| {
            pairs
                .iter()
                .rev()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v.clone())
        };
        let (settings, warnings) = Self::from_lookup(lookup);
        match warnings.first() {
            Some(w) => Err(w.clone()),
            None => Ok(settings),
        }
    }

    /// The one parser: each setting from `lookup(name)`; a value the table does not allow
    /// leaves the default and adds a warning naming the setting, the value and what it allows.
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> (Settings, Vec<String>) {
        let mut warnings = Vec::new();
        let mut s = Settings::default();
        let read = |name: &str| -> Option<(String, &'static str)> {
            let info = SETTINGS
                .iter()
                .find(|i| i.name == name)
                .expect("a listed setting");
            lookup(name).map(|v| (v.trim().to_string(), info.values))
        };
        let mut bad = |name: &str, value: &str, allowed: &str| {
            warnings.push(format!(
                "{name}={value:?} is not {allowed}; the default applies"
            ));
        };
        if let Some((v, _)) = read("LFSN_DEVICE") {
            if !v.is_empty() {
                s.device = Some(v);
            }
        }
        if let Some((v, allowed)) = read("LFSN_VALIDATION") {
            match v.as_str() {
                "1" | "on" | "true" => s.validation = Validation::Required,
                "sync" => s.validation = Validation::Synchronization,
                "" | "0" | "off" | "false" => {}
                _ => bad("LFSN_VALIDATION", &v, allowed),
            }
        }
        if let Some((v, allowed)) = read("LFSN_PIPELINE_CACHE") {
            match v.as_str() {
                "off" => {}
                "" => bad("LFSN_PIPELINE_CACHE", &v, allowed),
                dir => s.pipeline_cache = Some(PathBuf::from(dir)),
            }
        }
        if let Some((v, allowed)) = read("LFSN_DATA_DIR") {
            match v.as_str() {
                "" => bad("LFSN_DATA_DIR", &v, allowed),
                dir => s.data_dir = PathBuf::from(dir),
            }
        }
        if let Some((v, allowed)) = read("LFSN_FONT") {
            match v.as_str() {
                "" => bad("LFSN_FONT", &v, allowed),
                file => s.font = Some(PathBuf::from(file)),
            }
        }
        if let Some((v, allowed)) = read("LFSN_CONV_LOCAL") {
            let parts: Vec<Option<u32>> = v.split(',').map(|t| t.trim().parse().ok()).collect();
            match parts.as_slice() {
                [Some(x), Some(y)] if (1..=64).contains(x) && (1..=64).contains(y) => {
                    s.tuning.conv_local = Some([*x, *y]);
                }
                _ => bad("LFSN_CONV_LOCAL", &v, allowed),
            }
        }
        if let Some((v, allowed)) = read("LFSN_WINOGRAD") {
            match v.as_str() {
                "off" => s.tuning.winograd_min_tiles = Some(None),
                n => match n.parse::<usize>() {
                    Ok(n) => s.tuning.winograd_min_tiles = Some(Some(n)),
                    Err(_) => bad("LFSN_WINOGRAD", &v, allowed),
                },
            }
        }
        if let Some((v, allowed)) = read("LFSN_WINOGRAD_TILE") {
            match v.as_str() {
                "4" => s.tuning.winograd_tiles = Some(WinogradTiles::F4),
                "6" => s.tuning.winograd_tiles = Some(WinogradTiles::F6),
                "both" => s.tuning.winograd_tiles = Some(WinogradTiles::Both),
                _ => bad("LFSN_WINOGRAD_TILE", &v, allowed),
            }
        }
        if let Some((v, allowed)) = read("LFSN_WINOGRAD_LANE_CHANNELS") {
            match v.as_str() {
                "1" => s.tuning.winograd_channel_pairs = Some(false),
                "2" => s.tuning.winograd_channel_pairs = Some(true),
                _ => bad("LFSN_WINOGRAD_LANE_CHANNELS", &v, allowed),
            }
        }
        (s, warnings)
    }

    /// The device preference `device` stands for.
    pub fn device_preference(&self) -> DevicePreference {
        match &self.device {
            Some(d) => DevicePreference::Named(d.clone()),
            None => DevicePreference::Best,
        }
    }
}

/// `$XDG_CACHE_HOME/lfsn`, else `$HOME/.cache/lfsn`.
fn default_cache_dir(lookup: impl Fn(&str) -> Option<String>) -> Option<PathBuf> {
    if let Some(x) = lookup("XDG_CACHE_HOME").filter(|x| !x.is_empty()) {
        return Some(PathBuf::from(x).join("lfsn"));
    }
    lookup("HOME")
        .filter(|h| !h.is_empty())
        .map(|h| PathBuf::from(h).join(".cache").join("lfsn"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn of(pairs: &[(&str, &str)]) -> (Settings, Vec<String>) {
        Settings::from_lookup(|name| {
            pairs
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, v)| v.to_string())
        })
    }

    #[test]
    fn nothing_set_is_the_default() {
        assert_eq!(of(&[]), (Settings::default(), vec![]));
    }

    #[test]
    fn every_setting_parses() {
        let (s, w) = of(&[
            ("LFSN_DEVICE", "llvmpipe"),
            ("LFSN_VALIDATION", "sync"),
            ("LFSN_PIPELINE_CACHE", "/tmp/cache"),
            ("LFSN_DATA_DIR", "/data"),
            ("LFSN_FONT", "/f.ttf"),
            ("LFSN_CONV_LOCAL", "4, 2"),
            ("LFSN_WINOGRAD", "off"),
            ("LFSN_WINOGRAD_TILE", "both"),
            ("LFSN_WINOGRAD_LANE_CHANNELS", "1"),
        ]);
        assert!(w.is_empty(), "{w:?}");
        assert_eq!(
            s.device_preference(),
            DevicePreference::Named("llvmpipe".into())
        );
        assert_eq!(s.validation, Validation::Synchronization);
        assert_eq!(s.pipeline_cache, Some(PathBuf::from("/tmp/cache")));
        assert_eq!(s.data_dir, PathBuf::from("/data"));
        assert_eq!(s.font, Some(PathBuf::from("/f.ttf")));
        assert_eq!(
            s.tuning,
            TuningOverrides {
                conv_local: Some([4, 2]),
                winograd_min_tiles: Some(None),
                winograd_tiles: Some(WinogradTiles::Both),
                winograd_channel_pairs: Some(false),
            }
        );
        assert_eq!(
            of(&[("LFSN_WINOGRAD", "64")]).0.tuning.winograd_min_tiles,
            Some(Some(64))
        );
    }

    #[test]
    fn a_bad_value_warns_by_name_and_keeps_the_default() {
        for (name, value) in [
            ("LFSN_VALIDATION", "yes"),
            ("LFSN_CONV_LOCAL", "0,4"),
            ("LFSN_CONV_LOCAL", "8"),
            ("LFSN_CONV_LOCAL", "a,b"),
            ("LFSN_WINOGRAD", "sometimes"),
            ("LFSN_WINOGRAD_TILE", "5"),
            ("LFSN_WINOGRAD_LANE_CHANNELS", "3"),
            ("LFSN_DATA_DIR", ""),
        ] {
            let (s, w) = of(&[(name, value)]);
            assert_eq!(s, Settings::default(), "{name}={value}");
            assert_eq!(w.len(), 1, "{name}={value}: {w:?}");
            assert!(
                w[0].contains(name) && w[0].contains(&format!("{value:?}")),
                "{w:?}"
            );
        }
    }

    #[test]
    fn text_settings_are_strict() {
        let s = Settings::parse("# a host's settings\nLFSN_VALIDATION = 1\n\nLFSN_WINOGRAD=off\n")
            .unwrap();
        assert_eq!(s.validation, Validation::Required);
        assert_eq!(s.tuning.winograd_min_tiles, Some(None));
        assert_eq!(s.pipeline_cache, None, "no cache unless the host names one");
        for (text, says) in [
            ("LFSN_NOPE=1", "LFSN_NOPE is not a setting"),
            ("LFSN_VALIDATION", "is not NAME=VALUE"),
            ("LFSN_WINOGRAD_TILE=7", "LFSN_WINOGRAD_TILE=\"7\""),
        ] {
            let e = Settings::parse(text).unwrap_err();
            assert!(e.contains(says), "{text}: {e}");
        }
    }

    #[test]
    fn the_default_cache_follows_xdg_then_home() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |name: &str| {
                pairs
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(
            default_cache_dir(env(&[("XDG_CACHE_HOME", "/x"), ("HOME", "/h")])),
            Some(PathBuf::from("/x/lfsn"))
        );
        assert_eq!(
            default_cache_dir(env(&[("HOME", "/h")])),
            Some(PathBuf::from("/h/.cache/lfsn"))
        );
        assert_eq!(default_cache_dir(env(&[])), None);
    }
}
