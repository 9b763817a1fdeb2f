//! Writes volumes to try the readers on: the MNI template as NRRD (gzip, detached) and MetaImage
//! (compressed), and the torso phantom as a synthetic CT series (DICOM, in HU: air -1000, lung
//! about -840, soft tissue about -100 to 200, bone 1000) and as NIfTI.
//!
//!     cargo run --release --example write_volumes -- ../shared/data/mni152_t1_1mm.nii.gz scans

#[path = "../tests/common/formats.rs"]
mod formats;

use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, mni, out] = &args[..] else {
        eprintln!("usage: write_volumes MNI.nii.gz OUT_DIR");
        std::process::exit(2);
    };
    let out = Path::new(out);
    std::fs::create_dir_all(out).expect("create the output directory");
    let g = formats::Grid::mni(Path::new(mni));
    g.write_nrrd(&out.join("mni.nhdr"), "gzip", true);
    g.write_metaimage(&out.join("mni.mha"), true);
    let torso = lfsn::volume::Volume::open("phantom:torso:160", lfsn::volume::Window::Range)
        .expect("the torso phantom");
    // The phantom's y runs front to back; RAS's runs back to front.
    let [nx, ny, nz] = torso.dims;
    let mut values = Vec::with_capacity(torso.len());
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let q = torso.at(x, ny - 1 - y, z);
                values.push((-1000.0 + 2000.0 * f64::from(q) / 65535.0).round() as i16);
            }
        }
    }
    let ct = formats::Grid {
        dims: torso.dims,
        spacing: torso.spacing,
        origin: [0.0; 3],
        values,
    };
    ct.write_dicom(&out.join("ct-series"), "1.2.826.0.1.3680043.2.1125.1");
    ct.write_nifti(&out.join("ct.nii"));
    for name in ["mni.nhdr", "mni.mha", "ct-series", "ct.nii"] {
        println!("{}", out.join(name).display());
    }
}
