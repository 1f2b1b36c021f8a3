//! BOP formats (thodan/bop_toolkit, `docs/bop_datasets_format.md`): models info, scene
//! cameras, ground truth and its info, and results CSVs. Files use millimetres, as BOP
//! does; everything returned here is converted to metres.
//!
//! Each file type has a `load_*`/`save_*` pair, as `bop_toolkit_lib/inout.py`.

pub mod format;

pub use format::*;
