//! A light field on disk: `view_RR_CC.png` (RGBA8), `mosaic.png` (the rig's grid of views,
//! row 0 at the top), `lightfield.json` (what made it, the layout and each view's file),
//! optionally a quilt (`quilt.rs`) and the raw views as a safetensors tensor `views`
//! [views, H, W, 4]. Every file is written atomically.

mod quilt;
mod quilt_gpu;

pub use quilt::Quilt;
pub use quilt_gpu::QuiltCompositor;
#[cfg(test)]
pub(crate) use quilt_gpu::QuiltPush;

use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use crate::fsio::atomic_write;
use crate::render::{Rig, GRID};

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

/// The views of a light field; views that were not rendered are None.
#[derive(Debug, Clone)]
pub struct LightField {
    pub width: u32,
    pub height: u32,
    /// The rig's camera rows and columns.
    pub rows: usize,
    pub cols: usize,
    /// Premultiplied RGBA per view, height * width, row 0 at the top.
    pub views: Vec<Option<Vec<[f32; 4]>>>,
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

impl LightField {
    /// Places rendered views of the networks' 6 x 6 grid (in the order of `indices`) into their
    /// slots.
    pub fn from_views(width: u32, height: u32, indices: &[usize], pixels: &[[f32; 4]]) -> Self {
        Self::laid_out(width, height, [GRID, GRID], indices, pixels)
    }

    /// Places rendered views of `rig` (in the order of `indices`) into their slots.
    pub fn for_rig(rig: &Rig, indices: &[usize], pixels: &[[f32; 4]]) -> Self {
        let layout = [rig.rows as usize, rig.cols as usize];
        Self::laid_out(rig.width, rig.height, layout, indices, pixels)
    }

    fn laid_out(
        width: u32,
        height: u32,
        [rows, cols]: [usize; 2],
        indices: &[usize],
        pixels: &[[f32; 4]],
    ) -> Self {
        let n = (width * height) as usize;
        let mut views = vec![None; rows * cols];
        for (k, &i) in indices.iter().enumerate() {
            views[i] = Some(pixels[k * n..(k + 1) * n].to_vec());
        }
        LightField {
            width,
            height,
            rows,
            cols,
            views,
        }
    }

    /// The file of view `i`.
    pub fn view_file(&self, i: usize) -> String {
        format!("view_{:02}_{:02}.png", i / self.cols, i % self.cols)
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

    /// The mosaic of the rig's grid, each view composited over black; missing views stay
    /// black.
    pub fn mosaic_rgba8(&self) -> (u32, u32, Vec<u8>) {
        let (w, h) = (self.width as usize, self.height as usize);
        let (mw, mh) = (w * self.cols, h * self.rows);
        let mut out = vec![0u8; mw * mh * 4];
        for px in out.chunks_exact_mut(4) {
            px[3] = 255;
        }
        for (i, view) in self.views.iter().enumerate() {
            let Some(view) = view else { continue };
            let (r, c) = (i / self.cols, i % self.cols);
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

    /// Writes the views, the mosaic, the quilt when given (named from `stem`) and
    /// `lightfield.json` (`meta` with the layout, each view's file and the quilt's added) into
    /// `dir`.
    pub fn write_dir(
        &self,
        dir: &Path,
        meta: &serde_json::Value,
        quilt: Option<(&Quilt, &str)>,
    ) -> Result<(), OutputError> {
        std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
        let mut files = Vec::new();
        for (i, view) in self.views.iter().enumerate() {
            let Some(view) = view else { continue };
            let path = dir.join(self.view_file(i));
            let png = Self::png(self.width, self.height, Self::straight_rgba8(view))
                .map_err(|e| write_err(&path, e))?;
            atomic_write(&path, &png).map_err(|e| write_err(&path, e))?;
            files.push(serde_json::json!({
                "view": i, "row": i / self.cols, "column": i % self.cols, "file": self.view_file(i)
            }));
        }
        let path = dir.join("mosaic.png");
        let (mw, mh, mosaic) = self.mosaic_rgba8();
        let png = Self::png(mw, mh, mosaic).map_err(|e| write_err(&path, e))?;
        atomic_write(&path, &png).map_err(|e| write_err(&path, e))?;
        let mut meta = meta.clone();
        if let Some(m) = meta.as_object_mut() {
            m.insert(
                "layout".into(),
                serde_json::json!({
                    "rows": self.rows, "columns": self.cols, "order": "row-major, row 0 at the top",
                    "views": files,
                }),
            );
        }
        if let Some((q, stem)) = quilt {
            let name = q.file_name(stem);
            let path = dir.join(&name);
            let mut rgba = vec![0u8; q.bytes()];
            let views: Vec<Option<&[[f32; 4]]>> = self.views.iter().map(|v| v.as_deref()).collect();
            q.fill(&views, &mut rgba).map_err(|e| write_err(&path, e))?;
            let [qw, qh] = q.size();
            let png = Self::png(qw, qh, rgba).map_err(|e| write_err(&path, e))?;
            atomic_write(&path, &png).map_err(|e| write_err(&path, e))?;
            if let Some(m) = meta.as_object_mut() {
                let mut entry = serde_json::to_value(q).unwrap_or_default();
                entry["file"] = name.into();
                entry["tile_order"] = "tile 0 bottom-left, left to right, then upwards".into();
                m.insert("quilt".into(), entry);
            }
        }
        let path = dir.join("lightfield.json");
        let text = serde_json::to_string_pretty(&meta).map_err(|e| write_err(&path, e))?;
        atomic_write(&path, text.as_bytes()).map_err(|e| write_err(&path, e))
    }

    /// Writes the raw views as f32 tensor `views` [views, H, W, 4] (views not rendered are zero;
    /// metadata `lfsn.rendered_views` lists those that were).
    pub fn dump(&self, path: &Path) -> Result<(), OutputError> {
        let n = (self.width * self.height) as usize;
        let count = self.views.len();
        let mut data = vec![0.0f32; count * n * 4];
        let mut rendered = Vec::new();
        for (i, view) in self.views.iter().enumerate() {
            if let Some(view) = view {
                data[i * n * 4..(i + 1) * n * 4].copy_from_slice(bytemuck::cast_slice(view));
                rendered.push(i);
            }
        }
        let bytes: &[u8] = bytemuck::cast_slice(&data);
        let shape = vec![count, self.height as usize, self.width as usize, 4];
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
