//! Leaf utilities every layer may use: errors, hashing, seed streams, math, the four-lane f64
//! arithmetic, huge pages, file output, the signal stop, the checkpoint codec, NumPy's `.npy`
//! files, field validation, independent jobs on a few threads. Imports nothing else of the crate.

pub mod codec;
pub mod error;
pub mod hash;
pub(crate) mod hugepages;
pub mod io;
pub(crate) mod lanes;
pub mod math;
pub mod npy;
pub mod seed;
pub mod stop;
pub mod validate;
pub mod work;
