//! What a component is made of, read *before* compiling it: compiling is the one step whose
//! cost a guest controls before any budget applies (a valid 3.3 MB component of 300,000
//! never-called functions took 30 s and 1.7 GB), so its size, function count, code size and
//! nesting are bounded first, and a guest the host would refuse anyway (it imports
//! something, or does not export the contract) is refused without compiling it.
//!
//! This is one linear pass over the section headers (wasmparser, the parser wasmtime itself
//! uses; no validation, no recursion on the guest's nesting).

use wasmparser::{Parser, Payload};

use crate::error::ErrorKind;
use crate::limits::Limits;

/// The parts of a component that cost the host something to compile, and its interface.
#[derive(Debug, Default)]
pub(crate) struct Shape {
    /// Functions defined in all its core modules.
    pub functions: u64,
    /// Bytes of code in all its core modules.
    pub code_bytes: u64,
    /// Names the top-level component imports.
    pub imports: Vec<String>,
    /// Names the top-level component exports.
    pub exports: Vec<String>,
}

/// Reads the shape of `bytes`, refusing as soon as a bound of `limits` is passed.
pub(crate) fn shape(bytes: &[u8], limits: &Limits) -> Result<Shape, ErrorKind> {
    let too_large = |what: &str, got: u64, limit: u64, field: &str| ErrorKind::TooLarge {
        what: what.to_string(),
        got,
        limit,
        field: field.to_string(),
    };
    if bytes.len() as u64 > limits.max_component_bytes {
        return Err(too_large(
            "bytes",
            bytes.len() as u64,
            limits.max_component_bytes,
            "max_component_bytes",
        ));
    }
    let mut shape = Shape::default();
    // Depth 1 is the guest component itself; nested modules and components are deeper.
    let mut depth: u64 = 0;
    for payload in Parser::new(0).parse_all(bytes) {
        let payload = payload.map_err(|e| ErrorKind::Invalid(e.to_string()))?;
        match payload {
            Payload::Version { .. } => {
                depth += 1;
                if depth > limits.max_nesting {
                    return Err(too_large(
                        "levels of nested modules and components",
                        depth,
                        limits.max_nesting,
                        "max_nesting",
                    ));
                }
            }
            Payload::End(_) => depth = depth.saturating_sub(1),
            Payload::FunctionSection(reader) => {
                shape.functions += u64::from(reader.count());
                if shape.functions > limits.max_functions {
                    return Err(too_large(
                        "functions",
                        shape.functions,
                        limits.max_functions,
                        "max_functions",
                    ));
                }
            }
            Payload::CodeSectionStart { size, .. } => {
                shape.code_bytes += u64::from(size);
                if shape.code_bytes > limits.max_code_bytes {
                    return Err(too_large(
                        "bytes of code",
                        shape.code_bytes,
                        limits.max_code_bytes,
                        "max_code_bytes",
                    ));
                }
            }
            Payload::ComponentImportSection(reader) if depth == 1 => {
                for import in reader {
                    let import = import.map_err(|e| ErrorKind::Invalid(e.to_string()))?;
                    shape.imports.push(import.name.full_name().into_owned());
                }
            }
            Payload::ComponentExportSection(reader) if depth == 1 => {
                for export in reader {
                    let export = export.map_err(|e| ErrorKind::Invalid(e.to_string()))?;
                    shape.exports.push(export.name.full_name().into_owned());
                }
            }
            // A core module's imports are satisfied inside the component; only the
            // component's own imports reach the host.
            _ => {}
        }
    }
    Ok(shape)
}
