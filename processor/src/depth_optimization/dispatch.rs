//! Which kernel set a new [`GaussianKernel`](super::GaussianKernel) runs on: the widest
//! this CPU has (AVX-512, else AVX2, else the portable baseline).

use super::kernels::{InstructionSet, KernelSet};

/// The kernel set new kernels get.
pub(super) fn kernel_set() -> KernelSet {
    KernelSet::from_set(InstructionSet::Avx512)
        .or_else(|| KernelSet::from_set(InstructionSet::Avx2))
        .unwrap_or(KernelSet::BASELINE)
}
