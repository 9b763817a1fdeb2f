//! Compiles every `kernels/*.comp` to SPIR-V with shaderc's `glslc` and generates `Kernel`, an
//! enum of the compiled variants with their embedded SPIR-V.
//!
//! `glslc` is the system's (Debian/Ubuntu package `glslc`, or the Vulkan SDK's), so no build
//! profile compiles glslang from source. `GLSLC` names another binary.
//!
//! It also writes the C header that cbindgen generates from `src/ffi` to `OUT_DIR/lfsn.h`, which
//! the tests hold `include/lfsn.h` to.
//!
//! A kernel file may declare variants in a header line `// variants: NAME=DEF1,DEF2 NAME2=DEF3`;
//! each variant is compiled with its defines (`DEF` or `DEF=VALUE`). A file without that line is
//! compiled once, under its own name.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Variant {
    file: PathBuf,
    name: String,
    defines: Vec<(String, Option<String>)>,
}

fn camel(s: &str) -> String {
    s.split(['_', '-'])
        .filter(|p| !p.is_empty())
        .map(|p| {
            let mut c = p.chars();
            let first = c.next().unwrap().to_ascii_uppercase();
            std::iter::once(first).chain(c).collect::<String>()
        })
        .collect()
}

fn variants_of(file: &Path, source: &str) -> Vec<Variant> {
    let stem = file.file_stem().unwrap().to_string_lossy().to_string();
    let decl = source
        .lines()
        .find_map(|l| l.trim().strip_prefix("// variants:").map(str::to_string));
    match decl {
        None => vec![Variant {
            file: file.to_path_buf(),
            name: stem,
            defines: vec![],
        }],
        Some(list) => list
            .split_whitespace()
            .map(|item| {
                let (name, defs) = item.split_once('=').unwrap_or((item, ""));
                let defines = defs
                    .split(',')
                    .filter(|d| !d.is_empty())
                    .map(|d| match d.split_once(':') {
                        Some((k, v)) => (k.to_string(), Some(v.to_string())),
                        None => (d.to_string(), None),
                    })
                    .collect();
                Variant {
                    file: file.to_path_buf(),
                    name: format!("{stem}_{name}"),
                    defines,
                }
            })
            .collect(),
    }
}

/// The descriptor bindings a SPIR-V module uses (OpDecorate ... Binding N), sorted.
fn bindings_used(words: &[u32]) -> Vec<u32> {
    const OP_DECORATE: u32 = 71;
    const DECORATION_BINDING: u32 = 33;
    let mut out = Vec::new();
    let mut i = 5; // after the header
    while i < words.len() {
        let (len, op) = ((words[i] >> 16) as usize, words[i] & 0xffff);
        if op == OP_DECORATE && len >= 4 && words[i + 2] == DECORATION_BINDING {
            out.push(words[i + 3]);
        }
        i += len.max(1);
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// The `glslc` to run: `GLSLC`, else the Vulkan SDK's, else the one on `PATH`.
fn glslc_path() -> PathBuf {
    println!("cargo:rerun-if-env-changed=GLSLC");
    println!("cargo:rerun-if-env-changed=VULKAN_SDK");
    if let Some(path) = std::env::var_os("GLSLC") {
        return PathBuf::from(path);
    }
    if let Some(sdk) = std::env::var_os("VULKAN_SDK") {
        let path = Path::new(&sdk).join("bin").join("glslc");
        if path.exists() {
            return path;
        }
    }
    PathBuf::from("glslc")
}

/// Compiles every variant with `glslc`, one process per variant on every core, and returns each
/// module's SPIR-V words in the order of `variants`.
fn compile_all(
    glslc: &Path,
    variants: &[Variant],
    include: &Path,
    out_dir: &Path,
) -> Vec<Vec<u32>> {
    let next = AtomicUsize::new(0);
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut done: Vec<(usize, Result<Vec<u32>, String>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(v) = variants.get(i) else { break mine };
                        mine.push((i, compile(glslc, v, include, out_dir)));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("compile thread"))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter()
        .map(|(i, r)| {
            r.unwrap_or_else(|e| {
                panic!(
                    "compiling {} ({}): {e}",
                    variants[i].file.display(),
                    variants[i].name
                )
            })
        })
        .collect()
}

/// One variant to `OUT_DIR/NAME.spv`: Vulkan 1.2, SPIR-V 1.5, optimised for performance, with
/// debug info (names in validation messages and profiles).
fn compile(glslc: &Path, v: &Variant, include: &Path, out_dir: &Path) -> Result<Vec<u32>, String> {
    let spv_path = out_dir.join(format!("{}.spv", v.name));
    let mut cmd = Command::new(glslc);
    cmd.args([
        "-fshader-stage=compute",
        "--target-env=vulkan1.2",
        "--target-spv=spv1.5",
        "-O",
        "-g",
    ])
    .arg("-I")
    .arg(include);
    for (k, val) in &v.defines {
        match val {
            Some(val) => cmd.arg(format!("-D{k}={val}")),
            None => cmd.arg(format!("-D{k}")),
        };
    }
    cmd.arg("-o").arg(&spv_path).arg(&v.file);
    let output = cmd.output().map_err(|e| {
        format!(
            "running {}: {e}; install glslc (Debian/Ubuntu: apt install glslc) or the Vulkan SDK, \
             or set GLSLC to its path",
            glslc.display()
        )
    })?;
    if !output.status.success() {
        return Err(String::from_utf8_lossy(&output.stderr).into_owned());
    }
    let bytes = std::fs::read(&spv_path).map_err(|e| format!("{}: {e}", spv_path.display()))?;
    if bytes.len() % 4 != 0 {
        return Err(format!(
            "{}: not a whole number of words",
            spv_path.display()
        ));
    }
    Ok(bytes
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
        .collect())
}

/// The C ABI's header, as `include/lfsn.h` must read.
fn write_c_header(out_dir: &Path) {
    println!("cargo:rerun-if-changed=src/ffi");
    let config = cbindgen::Config {
        language: cbindgen::Language::C,
        include_guard: Some("LFSN_H".into()),
        header: Some(
            "/* lfsn C ABI. Generated by cbindgen from src/ffi/mod.rs (tests/c_host.rs checks it):\n * do not edit by hand. Thread safety: an engine may be used from any thread, one thread\n * at a time; different engines are independent; lfsn_last_error is per thread. */"
                .into(),
        ),
        documentation: true,
        cpp_compat: true,
        usize_is_size_t: true,
        enumeration: cbindgen::EnumConfig {
            rename_variants: cbindgen::RenameRule::QualifiedScreamingSnakeCase,
            ..Default::default()
        },
        ..Default::default()
    };
    cbindgen::Builder::new()
        .with_config(config)
        .with_src("src/ffi/mod.rs")
        .generate()
        .unwrap_or_else(|e| panic!("generating the C header from src/ffi: {e}"))
        .write_to_file(out_dir.join("lfsn.h"));
}

fn main() {
    let kernel_dir = Path::new("kernels");
    println!("cargo:rerun-if-changed=kernels");
    let mut files: Vec<PathBuf> = std::fs::read_dir(kernel_dir)
        .expect("kernels/ directory")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "comp"))
        .collect();
    files.sort();

    let glslc = glslc_path();
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let mut variants = Vec::new();
    for file in &files {
        println!("cargo:rerun-if-changed={}", file.display());
        let source = std::fs::read_to_string(file).unwrap();
        variants.extend(variants_of(file, &source));
    }
    let spirv = compile_all(&glslc, &variants, &kernel_dir.join("include"), &out_dir);
    write_c_header(&out_dir);

    let mut enum_src = String::new();
    let mut arms_name = String::new();
    let mut arms_spirv = String::new();
    let mut arms_bindings = String::new();
    let mut all = String::new();
    for (v, words) in variants.iter().zip(&spirv) {
        let ident = camel(&v.name);
        writeln!(enum_src, "    {ident},").unwrap();
        writeln!(arms_name, "            Kernel::{ident} => \"{}\",", v.name).unwrap();
        writeln!(
            arms_spirv,
            "            Kernel::{ident} => include_bytes!(concat!(env!(\"OUT_DIR\"), \"/{}.spv\")),",
            v.name
        )
        .unwrap();
        write!(all, "Kernel::{ident}, ").unwrap();
        let used = bindings_used(words);
        writeln!(arms_bindings, "            Kernel::{ident} => &{used:?},").unwrap();
    }
    if let Ok(include_dir) = std::fs::read_dir(kernel_dir.join("include")) {
        for e in include_dir {
            println!("cargo:rerun-if-changed={}", e.unwrap().path().display());
        }
    }

    let generated = format!(
        "/// Every compiled kernel variant (generated by build.rs from `kernels/*.comp`).\n\
         #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]\n\
         pub enum Kernel {{\n{enum_src}}}\n\n\
         impl Kernel {{\n\
         \x20   /// All variants, in file order.\n\
         \x20   pub const ALL: &'static [Kernel] = &[{all}];\n\n\
         \x20   /// The variant's name: the file stem, then `_variant` where the file declares variants.\n\
         \x20   pub fn name(self) -> &'static str {{\n        match self {{\n{arms_name}        }}\n    }}\n\n\
         \x20   /// The descriptor bindings the compiled module uses (from its SPIR-V), sorted.\n\
         \x20   pub fn bindings_used(self) -> &'static [u32] {{\n        match self {{\n{arms_bindings}        }}\n    }}\n\n\
         \x20   /// The SPIR-V module as bytes (a multiple of 4 long).\n\
         \x20   pub fn spirv_bytes(self) -> &'static [u8] {{\n        match self {{\n{arms_spirv}        }}\n    }}\n}}\n"
    );
    std::fs::write(out_dir.join("kernels.rs"), generated).unwrap();
}
