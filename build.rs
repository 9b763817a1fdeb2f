//! Compiles every `kernels/*.comp` to SPIR-V with shaderc's `glslc` and generates `Kernel`, an
//! enum of the compiled variants with their embedded SPIR-V.
//!
//! `glslc` is the system's (Debian/Ubuntu package `glslc`, or the Vulkan SDK's), so no build
//! profile compiles glslang from source. `GLSLC` names another binary.
//!
//! It also writes the C header that cbindgen generates from `src/ffi` to `OUT_DIR/lfsn.h`, which
//! the tests hold `include/lfsn.h` to.
//!
//! A kernel file declares its variants one a header line, `// variants: NAME=DEF1,DEF2:VALUE`;
//! each is compiled with its defines. `// bench-variants:` lines declare variants only benches
//! use, compiled with the cargo feature `bench-kernels`. A file without such lines is compiled
//! once, under its own name.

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

/// The variants a kernel file declares, one a header line: `// variants: NAME=DEF1,DEF2`, and
/// `// bench-variants: NAME=...` for those only benches use, compiled with the cargo feature
/// `bench-kernels`. A file with neither is compiled once, under its own name.
fn variants_of(file: &Path, source: &str, with_bench: bool) -> Vec<Variant> {
    let stem = file.file_stem().unwrap().to_string_lossy().to_string();
    let mut declared = false;
    let mut variants = Vec::new();
    for line in source.lines().map(str::trim) {
        let item = if let Some(item) = line.strip_prefix("// variants:") {
            item
        } else if let Some(item) = line.strip_prefix("// bench-variants:") {
            declared = true;
            if !with_bench {
                continue;
            }
            item
        } else {
            continue;
        };
        declared = true;
        let item = item.trim();
        assert!(
            !item.is_empty() && !item.contains(char::is_whitespace),
            "{}: one variant per header line, got {item:?}",
            file.display()
        );
        let (name, defs) = item.split_once('=').unwrap_or((item, ""));
        let defines = defs
            .split(',')
            .filter(|d| !d.is_empty())
            .map(|d| match d.split_once(':') {
                Some((k, v)) => (k.to_string(), Some(v.to_string())),
                None => (d.to_string(), None),
            })
            .collect();
        variants.push(Variant {
            file: file.to_path_buf(),
            name: format!("{stem}_{name}"),
            defines,
        });
    }
    if !declared {
        variants.push(Variant {
            file: file.to_path_buf(),
            name: stem,
            defines: vec![],
        });
    }
    variants
}

/// What build.rs reads back from a compiled module (SPIR-V reflection): the descriptor at each
/// binding, the push-constant block's size, the specialization-constant ids, and the size of
/// every named block (uniform, storage or push constant), so that the host can check its layouts
/// against the shader's.
struct Reflection {
    /// (binding, descriptor kind), sorted by binding.
    descriptors: Vec<(u32, &'static str)>,
    push_constant_bytes: u32,
    spec_ids: Vec<u32>,
    /// (block type name, bytes up to the end of its last member).
    blocks: Vec<(String, u32)>,
}

enum Ty {
    Scalar(u32),
    Vector(u32, u32),
    Matrix(u32, u32),
    Array(u32, u32),
    RuntimeArray,
    Struct(Vec<u32>),
    /// The pointee type.
    Pointer(u32),
    Image {
        dim: u32,
        sampled: u32,
    },
    SampledImage(u32),
    Other,
}

fn reflect(words: &[u32]) -> Reflection {
    use std::collections::HashMap;
    const STORAGE_UNIFORM_CONSTANT: u32 = 0;
    const STORAGE_UNIFORM: u32 = 2;
    const STORAGE_PUSH_CONSTANT: u32 = 9;
    const STORAGE_STORAGE_BUFFER: u32 = 12;
    const DIM_BUFFER: u32 = 5;
    let mut names: HashMap<u32, String> = HashMap::new();
    let mut offsets: HashMap<(u32, u32), u32> = HashMap::new();
    let mut strides: HashMap<u32, u32> = HashMap::new();
    let mut matrix_strides: HashMap<(u32, u32), u32> = HashMap::new();
    let mut bindings: HashMap<u32, u32> = HashMap::new();
    let mut buffer_blocks = std::collections::HashSet::new();
    let mut spec_ids = Vec::new();
    let mut types: HashMap<u32, Ty> = HashMap::new();
    let mut constants: HashMap<u32, u32> = HashMap::new();
    let mut variables = Vec::new();
    let mut i = 5;
    while i < words.len() {
        let (len, op) = ((words[i] >> 16) as usize, words[i] & 0xffff);
        let w = &words[i..i + len.max(1)];
        match op {
            5 => {
                let bytes: Vec<u8> = w[2..].iter().flat_map(|x| x.to_le_bytes()).collect();
                let end = bytes.iter().position(|&c| c == 0).unwrap_or(bytes.len());
                names.insert(w[1], String::from_utf8_lossy(&bytes[..end]).into_owned());
            }
            71 => match w[2] {
                1 => spec_ids.push(w[3]),
                3 => {
                    buffer_blocks.insert(w[1]);
                }
                6 => {
                    strides.insert(w[1], w[3]);
                }
                33 => {
                    bindings.insert(w[1], w[3]);
                }
                _ => {}
            },
            72 => match w[3] {
                35 => {
                    offsets.insert((w[1], w[2]), w[4]);
                }
                7 => {
                    matrix_strides.insert((w[1], w[2]), w[4]);
                }
                _ => {}
            },
            20 => {
                types.insert(w[1], Ty::Scalar(4));
            }
            21 | 22 => {
                types.insert(w[1], Ty::Scalar(w[2] / 8));
            }
            23 => {
                types.insert(w[1], Ty::Vector(w[2], w[3]));
            }
            24 => {
                types.insert(w[1], Ty::Matrix(w[2], w[3]));
            }
            25 => {
                types.insert(
                    w[1],
                    Ty::Image {
                        dim: w[3],
                        sampled: w[7],
                    },
                );
            }
            27 => {
                types.insert(w[1], Ty::SampledImage(w[2]));
            }
            28 => {
                types.insert(w[1], Ty::Array(w[2], w[3]));
            }
            29 => {
                types.insert(w[1], Ty::RuntimeArray);
            }
            30 => {
                types.insert(w[1], Ty::Struct(w[2..].to_vec()));
            }
            32 => {
                types.insert(w[1], Ty::Pointer(w[3]));
            }
            43 => {
                constants.insert(w[2], w[3]);
            }
            59 => variables.push((w[1], w[2], w[3])),
            19 | 26 | 33 => {
                types.insert(w[1], Ty::Other);
            }
            _ => {}
        }
        i += len.max(1);
    }
    /// The decorations and types a size needs.
    struct Layout<'a> {
        types: &'a HashMap<u32, Ty>,
        constants: &'a HashMap<u32, u32>,
        strides: &'a HashMap<u32, u32>,
        offsets: &'a HashMap<(u32, u32), u32>,
        matrix_strides: &'a HashMap<(u32, u32), u32>,
    }
    /// Bytes a value of `ty` spans (offsets and strides come from the decorations, so only
    /// the extent is computed); `matrix_stride` is the member's, for a matrix.
    fn size(l: &Layout, ty: u32, matrix_stride: Option<u32>) -> u32 {
        match l.types.get(&ty) {
            Some(Ty::Scalar(b)) => *b,
            Some(Ty::Vector(e, n)) => size(l, *e, None) * n,
            Some(Ty::Matrix(c, n)) => matrix_stride.unwrap_or_else(|| size(l, *c, None)) * n,
            Some(Ty::Array(e, len)) => {
                let n = l.constants.get(len).copied().unwrap_or(0);
                l.strides
                    .get(&ty)
                    .copied()
                    .unwrap_or_else(|| size(l, *e, None))
                    * n
            }
            Some(Ty::Struct(members)) => members
                .iter()
                .enumerate()
                .map(|(m, &t)| {
                    let key = (ty, m as u32);
                    let off = l.offsets.get(&key).copied().unwrap_or(0);
                    off + size(l, t, l.matrix_strides.get(&key).copied())
                })
                .max()
                .unwrap_or(0),
            _ => 0,
        }
    }
    let layout = Layout {
        types: &types,
        constants: &constants,
        strides: &strides,
        offsets: &offsets,
        matrix_strides: &matrix_strides,
    };
    let sizeof = |t| size(&layout, t, None);
    let mut descriptors = Vec::new();
    let mut push_constant_bytes = 0;
    let mut blocks = Vec::new();
    for &(ptr, var, storage) in &variables {
        let Some(Ty::Pointer(pointee)) = types.get(&ptr) else {
            continue;
        };
        let pointee = *pointee;
        if storage == STORAGE_PUSH_CONSTANT {
            push_constant_bytes = sizeof(pointee);
        }
        if matches!(types.get(&pointee), Some(Ty::Struct(_))) {
            if let Some(name) = names.get(&pointee) {
                blocks.push((name.clone(), sizeof(pointee)));
            }
        }
        let Some(&binding) = bindings.get(&var) else {
            continue;
        };
        let image = |t: u32| match types.get(&t) {
            Some(Ty::Image { dim, sampled }) => Some((*dim, *sampled)),
            _ => None,
        };
        let kind = match (storage, types.get(&pointee)) {
            (STORAGE_STORAGE_BUFFER, _) => "StorageBuffer",
            (STORAGE_UNIFORM, _) if buffer_blocks.contains(&pointee) => "StorageBuffer",
            (STORAGE_UNIFORM, _) => "UniformBuffer",
            (STORAGE_UNIFORM_CONSTANT, Some(Ty::SampledImage(img))) => match image(*img) {
                Some((DIM_BUFFER, _)) => "UniformTexelBuffer",
                _ => "Other",
            },
            (
                STORAGE_UNIFORM_CONSTANT,
                Some(Ty::Image {
                    dim: DIM_BUFFER,
                    sampled: 2,
                }),
            ) => "StorageTexelBuffer",
            _ => "Other",
        };
        descriptors.push((binding, kind));
    }
    descriptors.sort_unstable();
    spec_ids.sort_unstable();
    spec_ids.dedup();
    blocks.sort();
    blocks.dedup();
    Reflection {
        descriptors,
        push_constant_bytes,
        spec_ids,
        blocks,
    }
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
            "/* lfsn C ABI. Generated by cbindgen from src/ffi/mod.rs (tests/suite/c_host.rs checks it):\n * do not edit by hand. Thread safety: an engine may be used from any thread, one thread\n * at a time; different engines are independent; lfsn_last_error is per thread. */"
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

/// `pub mod spec_id` from the `#define SPEC_NAME N` lines of kernels/include/spec_ids.glsl, so
/// the host names the ids the kernels declare.
fn spec_id_module(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = String::from(
        "\n/// Specialization-constant ids (generated from kernels/include/spec_ids.glsl).\npub mod spec_id {\n",
    );
    for line in text.lines() {
        let mut words = line.split_whitespace();
        if let (Some("#define"), Some(name), Some(value)) =
            (words.next(), words.next(), words.next())
        {
            if let Some(name) = name.strip_prefix("SPEC_") {
                let value: u32 = value
                    .parse()
                    .unwrap_or_else(|_| panic!("{}: {line:?} is not an id", path.display()));
                writeln!(out, "    pub const {name}: u32 = {value};").unwrap();
            }
        }
    }
    out.push_str("}\n");
    out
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
    let with_bench = std::env::var_os("CARGO_FEATURE_BENCH_KERNELS").is_some();
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let mut variants = Vec::new();
    for file in &files {
        println!("cargo:rerun-if-changed={}", file.display());
        let source = std::fs::read_to_string(file).unwrap();
        variants.extend(variants_of(file, &source, with_bench));
    }
    let spirv = compile_all(&glslc, &variants, &kernel_dir.join("include"), &out_dir);
    write_c_header(&out_dir);

    let mut enum_src = String::new();
    let mut arms_name = String::new();
    let mut arms_spirv = String::new();
    let mut arms_descriptors = String::new();
    let mut arms_push = String::new();
    let mut arms_spec = String::new();
    let mut arms_blocks = String::new();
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
        let r = reflect(words);
        let descriptors: Vec<String> = r
            .descriptors
            .iter()
            .map(|(b, kind)| format!("({b}, Descriptor::{kind})"))
            .collect();
        writeln!(
            arms_descriptors,
            "            Kernel::{ident} => &[{}],",
            descriptors.join(", ")
        )
        .unwrap();
        writeln!(
            arms_push,
            "            Kernel::{ident} => {},",
            r.push_constant_bytes
        )
        .unwrap();
        writeln!(
            arms_spec,
            "            Kernel::{ident} => &{:?},",
            r.spec_ids
        )
        .unwrap();
        writeln!(
            arms_blocks,
            "            Kernel::{ident} => &{:?},",
            r.blocks
        )
        .unwrap();
    }
    if let Ok(include_dir) = std::fs::read_dir(kernel_dir.join("include")) {
        for e in include_dir {
            println!("cargo:rerun-if-changed={}", e.unwrap().path().display());
        }
    }

    let method = |doc: &str, signature: &str, arms: &str| {
        format!(
            "    /// {doc}\n    pub fn {signature} {{\n        match self {{\n{arms}        }}\n    }}\n\n"
        )
    };
    let mut generated = String::new();
    generated.push_str(
        "/// Every compiled kernel variant (generated by build.rs from `kernels/*.comp`).\n\
         #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]\n",
    );
    writeln!(generated, "pub enum Kernel {{\n{enum_src}}}\n").unwrap();
    generated.push_str("impl Kernel {\n    /// All variants, in file order.\n");
    writeln!(
        generated,
        "    pub const ALL: &'static [Kernel] = &[{all}];\n"
    )
    .unwrap();
    generated.push_str(&method(
        "The variant's name: the file stem, then `_variant` where the file declares variants.",
        "name(self) -> &'static str",
        &arms_name,
    ));
    generated.push_str(&method(
        "The descriptors the compiled module declares, (binding, kind), sorted by binding.",
        "descriptors(self) -> &'static [(u32, Descriptor)]",
        &arms_descriptors,
    ));
    generated.push_str(&method(
        "Bytes of the module's push-constant block (0 without one).",
        "push_constant_bytes(self) -> u32",
        &arms_push,
    ));
    generated.push_str(&method(
        "The specialization-constant ids the module declares, sorted.",
        "spec_ids(self) -> &'static [u32]",
        &arms_spec,
    ));
    generated.push_str(&method(
        "Every named block (uniform, storage, push constant) with its bytes up to the end of its last member.",
        "blocks(self) -> &'static [(&'static str, u32)]",
        &arms_blocks,
    ));
    generated.push_str(&method(
        "The SPIR-V module as bytes (a multiple of 4 long).",
        "spirv_bytes(self) -> &'static [u8]",
        &arms_spirv,
    ));
    generated.push_str("}\n");
    generated.push_str(&spec_id_module(
        &kernel_dir.join("include").join("spec_ids.glsl"),
    ));
    std::fs::write(out_dir.join("kernels.rs"), generated).unwrap();
}
