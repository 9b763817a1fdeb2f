//! Compiles every `kernels/*.comp` to SPIR-V with shaderc and generates `Kernel`, an enum of the
//! compiled variants with their embedded SPIR-V.
//!
//! A kernel file may declare variants in a header line `// variants: NAME=DEF1,DEF2 NAME2=DEF3`;
//! each variant is compiled with its defines (`DEF` or `DEF=VALUE`). A file without that line is
//! compiled once, under its own name.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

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

fn main() {
    let kernel_dir = Path::new("kernels");
    println!("cargo:rerun-if-changed=kernels");
    let mut files: Vec<PathBuf> = std::fs::read_dir(kernel_dir)
        .expect("kernels/ directory")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "comp"))
        .collect();
    files.sort();

    let compiler = shaderc::Compiler::new().expect("shaderc compiler");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let mut variants = Vec::new();
    for file in &files {
        println!("cargo:rerun-if-changed={}", file.display());
        let source = std::fs::read_to_string(file).unwrap();
        variants.extend(
            variants_of(file, &source)
                .into_iter()
                .map(|v| (v, source.clone())),
        );
    }

    let mut enum_src = String::new();
    let mut arms_name = String::new();
    let mut arms_spirv = String::new();
    let mut arms_bindings = String::new();
    let mut all = String::new();
    for (v, source) in &variants {
        let mut opts = shaderc::CompileOptions::new().unwrap();
        opts.set_target_env(
            shaderc::TargetEnv::Vulkan,
            shaderc::EnvVersion::Vulkan1_2 as u32,
        );
        opts.set_target_spirv(shaderc::SpirvVersion::V1_5);
        opts.set_optimization_level(shaderc::OptimizationLevel::Performance);
        opts.set_generate_debug_info();
        for (k, val) in &v.defines {
            opts.add_macro_definition(k, val.as_deref());
        }
        opts.set_include_callback(|name, _ty, _src, _depth| {
            let path = kernel_dir.join("include").join(name);
            std::fs::read_to_string(&path)
                .map(|content| shaderc::ResolvedInclude {
                    resolved_name: path.display().to_string(),
                    content,
                })
                .map_err(|e| format!("{}: {e}", path.display()))
        });
        let artifact = compiler
            .compile_into_spirv(
                source,
                shaderc::ShaderKind::Compute,
                &v.file.display().to_string(),
                "main",
                Some(&opts),
            )
            .unwrap_or_else(|e| panic!("compiling {} ({}): {e}", v.file.display(), v.name));
        let spv_path = out_dir.join(format!("{}.spv", v.name));
        std::fs::write(&spv_path, artifact.as_binary_u8()).unwrap();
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
        let used = bindings_used(artifact.as_binary());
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
