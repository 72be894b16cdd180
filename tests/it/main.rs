//! The integration tests of `muster`, in one test binary (`cargo test -p muster --test it`).

mod allocate;
mod allocate_norms;
mod common;
mod decode_fuzz;
mod golden;
mod infer;
