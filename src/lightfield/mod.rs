//! A light field on disk: `view_RR_CC.png` (RGBA8), `mosaic.png` (the 6 x 6 grid, row 0
//! at the top), `lightfield.json`, and optionally the raw views as a safetensors tensor `views`
//! [36, H, W, 4]. Every file is written atomically.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use crate::fsio::atomic_write;
use crate::render::{GRID, VIEWS};

/// Errors of writing a light field.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {message}")]
    Write { path: PathBuf, message: String },
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The 36 views of a light field; views that were not rendered are None.
#[derive(Debug, Clone)]
pub struct LightField {
    pub width: u32,
    pub height: u32,
    /// Premultiplied RGBA per view, height * width, row 0 at the top.
    pub views: Vec<Option<Vec<[f32; 4]>>>,
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

impl LightField {
    /// Places rendered views (in the order of `indices`) into their grid slots.
    pub fn from_views(width: u32, height: u32, indices: &[usize], pixels: &[[f32; 4]]) -> Self {
        let n = (width * height) as usize;
        let mut views = vec![None; VIEWS];
        for (k, &i) in indices.iter().enumerate() {
            views[i] = Some(pixels[k * n..(k + 1) * n].to_vec());
        }
        LightField {
            width,
            height,
            views,
        }
    }

    /// RGBA8 of a view with the premultiplied colour quantised as it is (what `render` compares).
    pub fn premultiplied_rgba8(view: &[[f32; 4]]) -> Vec<u8> {
        view.iter().flat_map(|p| p.map(to_u8)).collect()
    }

    /// RGBA8 with straight alpha, as PNG expects.
    pub fn straight_rgba8(view: &[[f32; 4]]) -> Vec<u8> {
        view.iter()
            .flat_map(|p| {
                let a = p[3];
                let un = |c: f32| if a > 0.0 { c / a } else { 0.0 };
                [to_u8(un(p[0])), to_u8(un(p[1])), to_u8(un(p[2])), to_u8(a)]
            })
            .collect()
    }

    fn png(width: u32, height: u32, rgba: Vec<u8>) -> Result<Vec<u8>, String> {
        let img = image::RgbaImage::from_raw(width, height, rgba).ok_or("image size mismatch")?;
        let mut bytes = Vec::new();
        img.write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png)
            .map_err(|e| e.to_string())?;
        Ok(bytes)
    }

    /// The 6 x 6 mosaic, each view composited over black; missing views stay black.
    pub fn mosaic_rgba8(&self) -> (u32, u32, Vec<u8>) {
        let (w, h) = (self.width as usize, self.height as usize);
        let (mw, mh) = (w * GRID, h * GRID);
        let mut out = vec![0u8; mw * mh * 4];
        for px in out.chunks_exact_mut(4) {
            px[3] = 255;
        }
        for (i, view) in self.views.iter().enumerate() {
            let Some(view) = view else { continue };
            let (r, c) = (i / GRID, i % GRID);
            for y in 0..h {
                for x in 0..w {
                    let p = view[y * w + x];
                    let o = ((r * h + y) * mw + c * w + x) * 4;
                    out[o] = to_u8(p[0]);
                    out[o + 1] = to_u8(p[1]);
                    out[o + 2] = to_u8(p[2]);
                }
            }
        }
        (mw as u32, mh as u32, out)
    }

    /// Writes the views, the mosaic and `lightfield.json` (`meta`) into `dir`.
    pub fn write_dir(&self, dir: &Path, meta: &serde_json::Value) -> Result<(), OutputError> {
        std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
        for (i, view) in self.views.iter().enumerate() {
            let Some(view) = view else { continue };
            let path = dir.join(format!("view_{:02}_{:02}.png", i / GRID, i % GRID));
            let png = Self::png(self.width, self.height, Self::straight_rgba8(view))
                .map_err(|e| write_err(&path, e))?;
            atomic_write(&path, &png).map_err(|e| write_err(&path, e))?;
        }
        let path = dir.join("mosaic.png");
        let (mw, mh, mosaic) = self.mosaic_rgba8();
        let png = Self::png(mw, mh, mosaic).map_err(|e| write_err(&path, e))?;
        atomic_write(&path, &png).map_err(|e| write_err(&path, e))?;
        let path = dir.join("lightfield.json");
        let text = serde_json::to_string_pretty(meta).map_err(|e| write_err(&path, e))?;
        atomic_write(&path, text.as_bytes()).map_err(|e| write_err(&path, e))
    }

    /// Writes the raw views as f32 tensor `views` [36, H, W, 4] (views not rendered are zero;
    /// metadata `lfsn.rendered_views` lists those that were).
    pub fn dump(&self, path: &Path) -> Result<(), OutputError> {
        let n = (self.width * self.height) as usize;
        let mut data = vec![0.0f32; VIEWS * n * 4];
        let mut rendered = Vec::new();
        for (i, view) in self.views.iter().enumerate() {
            if let Some(view) = view {
                data[i * n * 4..(i + 1) * n * 4].copy_from_slice(bytemuck::cast_slice(view));
                rendered.push(i);
            }
        }
        let bytes: &[u8] = bytemuck::cast_slice(&data);
        let shape = vec![VIEWS, self.height as usize, self.width as usize, 4];
        let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape, bytes)
            .map_err(|e| write_err(path, e))?;
        let meta = HashMap::from([(
            "lfsn.rendered_views".to_string(),
            serde_json::to_string(&rendered).unwrap_or_default(),
        )]);
        let out = safetensors::tensor::serialize([("views", view)], &Some(meta))
            .map_err(|e| write_err(path, e))?;
        atomic_write(path, &out).map_err(|e| write_err(path, e))
    }
}
