//! Backing a batch's memory with 2 MiB pages (Linux transparent huge pages).
//!
//! A batch of 4096 duct-flight envs spans ≈20 MiB in thousands of 4 KiB pages, more than the
//! TLB maps, so a step pays a page walk per env on top of its cache misses. After a batch is
//! built, [`HugeRegions::collapse`] asks the kernel (`madvise(MADV_COLLAPSE)`, Linux ≥ 6.1;
//! independent of the system's THP setting) to move each 2 MiB region the batch touches onto
//! one huge page. Measured with `ductbench bench env`: see the README's speed table.
//!
//! A hint only: contents and addresses stay the same, so no result can depend on it; where
//! the kernel refuses (older kernel, no free huge page, region shared with another mapping)
//! or on other systems nothing happens.

use std::collections::BTreeSet;

/// Huge page size on x86-64, bytes.
const HUGE_PAGE: usize = 2 << 20;

/// The 2 MiB-aligned regions a set of address ranges touches.
#[derive(Debug, Default)]
pub(crate) struct HugeRegions(BTreeSet<usize>);

impl HugeRegions {
    /// Adds the `bytes` bytes at `addr` (none when `bytes == 0`).
    pub(crate) fn add(&mut self, addr: *const u8, bytes: usize) {
        if bytes == 0 {
            return;
        }
        let a = addr as usize;
        let z = a.saturating_add(bytes - 1);
        self.0.extend(a / HUGE_PAGE..=z / HUGE_PAGE);
    }

    /// Adds slice `s`.
    pub(crate) fn add_slice<T>(&mut self, s: &[T]) {
        self.add(s.as_ptr() as *const u8, std::mem::size_of_val(s));
    }

    /// Asks the kernel to back each region with a huge page (a hint: a refusal changes
    /// nothing else). Returns how many regions it moved (or found already on one) and how
    /// many were asked for; none on systems other than Linux.
    pub(crate) fn collapse(&self) -> (usize, usize) {
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_os = "linux")]
        for &r in &self.0 {
            // SAFETY: MADV_COLLAPSE changes no contents or addresses of the range (the kernel
            // copies the pages into a huge page under its own locks); an unmapped or
            // unsuitable range only makes the call fail.
            let rc = unsafe {
                libc::madvise(
                    (r * HUGE_PAGE) as *mut libc::c_void,
                    HUGE_PAGE,
                    libc::MADV_COLLAPSE,
                )
            };
            done += usize::from(rc == 0);
        }
        (done, self.0.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_cover_each_touched_2_mib_block_once() {
        let mut r = HugeRegions::default();
        r.add(std::ptr::null::<u8>().wrapping_add(HUGE_PAGE - 1), 2);
        assert_eq!(r.0.iter().copied().collect::<Vec<_>>(), vec![0, 1]);
        r.add(std::ptr::null::<u8>().wrapping_add(HUGE_PAGE), HUGE_PAGE);
        assert_eq!(r.0.len(), 2);
        r.add(std::ptr::null::<u8>().wrapping_add(5 * HUGE_PAGE), 0);
        assert_eq!(r.0.len(), 2);
    }

    #[test]
    fn collapsing_keeps_contents() {
        let v: Vec<u64> = (0..1u64 << 20)
            .map(|i| i.wrapping_mul(0x9e37_79b9))
            .collect();
        let mut r = HugeRegions::default();
        r.add_slice(&v);
        let (done, asked) = r.collapse();
        assert!(done <= asked && asked >= 4, "{done} of {asked}");
        assert!(v
            .iter()
            .enumerate()
            .all(|(i, &x)| x == (i as u64).wrapping_mul(0x9e37_79b9)));
    }
}
