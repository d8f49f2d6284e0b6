//! Copying a payload by its used bytes ([`Message::used_len`]): a `Truth` carries a table of
//! `MAX_ROBOTS` entries of which a run uses `count`; publishing it or keeping a copy moves the
//! header and those entries, not the whole table (docs/CONTRACT.md, "What a larger table
//! costs"): the sends of [`TopicPublisher`] and the kept copy of [`TopicSubscriber`].

use std::cell::Ref;

use super::{IpcError, IpcErrorKind, TopicPublisher, TopicSubscriber};
use crate::wire::msg::{Header, Message};

/// Copies the used bytes of `src` over `*dst` and zeroes those of `*dst` from there up to
/// `dirty` (the bytes of `*dst` that may not be zero); returns the used length written. `*dst`
/// then holds `src` with every byte past the used ones zero — equal to `src` itself when `src`
/// keeps the contract (its unused bytes zero).
///
/// # Safety
/// `dst` must be valid for writes of a `T`, and every byte of `*dst` at and past `dirty` must be
/// zero (a fresh iceoryx2 chunk: iceoryx2 zeroes a data segment when it creates it).
unsafe fn copy_used<T: Message>(dst: *mut T, src: &T, dirty: usize) -> usize {
    let size = core::mem::size_of::<T>();
    let len = src.used_len().min(size);
    let dst = dst.cast::<u8>();
    // SAFETY: `src` is a whole `T` (`len` ≤ its size); `dst` is valid for `size` bytes (the
    // caller) and does not overlap a shared reference.
    unsafe {
        core::ptr::copy_nonoverlapping((src as *const T).cast::<u8>(), dst, len);
        let dirty = dirty.min(size);
        if dirty > len {
            core::ptr::write_bytes(dst.add(len), 0, dirty - len);
        }
    }
    len
}

impl<T: Message> TopicPublisher<T> {
    /// Loans a chunk, writes the used bytes of `value` into it, lets `stamp` set its header,
    /// sends.
    pub(super) fn send(&self, value: &T, stamp: impl FnOnce(&mut Header)) -> Result<usize, IpcError> {
        // the send connects every subscriber there is (delivering its history): they are served
        // (listed again only when their number changed: a send must stay cheap)
        if self.subscribers() != self.served.borrow().len() {
            self.subscriber_ids(&mut self.served.borrow_mut());
        }
        let mut sample =
            self.publisher.loan_uninit().map_err(|e| self.err(IpcErrorKind::Send, "loaning a sample", e))?;
        let dirty = self.dirty.get();
        // SAFETY: the chunk is a whole `T` of this publisher's data segment, which iceoryx2
        // zeroed when it created it; every write into it went through here (or through
        // `publisher()`, which marks everything dirty), so its bytes past `dirty` are zero.
        // After the copy every byte is written or zero: the payload is initialised.
        let mut sample = unsafe {
            let len = copy_used(sample.payload_mut().as_mut_ptr(), value, dirty);
            self.dirty.set(dirty.max(len));
            sample.assume_init()
        };
        stamp(sample.payload_mut().header_mut());
        sample.send().map_err(|e| self.err(IpcErrorKind::Send, "sending a sample", e))
    }
}

impl<T: Message> TopicSubscriber<T> {
    /// Copies `v` into `last` by its used bytes.
    pub(super) fn keep(&self, v: &T) {
        let mut last = self.last.borrow_mut();
        // SAFETY: `last` is a whole `T`, zero past `last_dirty` (the invariant of that field).
        let len = unsafe { copy_used(&mut **last, v, self.last_dirty.get()) };
        self.last_dirty.set(len);
        self.has_last.set(true);
    }

    /// Copy of the newest sample ever received through [`Self::latest`] / [`Self::drain`]
    /// (does not receive).
    pub fn last(&self) -> Option<T> {
        self.has_last.get().then(|| **self.last.borrow())
    }

    /// The newest sample ever received, borrowed (no copy of a 74 KB truth table); release it
    /// before the next [`Self::latest`] / [`Self::drain`] (they panic while it is held).
    pub fn last_ref(&self) -> Option<Ref<'_, T>> {
        self.has_last.get().then(|| Ref::map(self.last.borrow(), |b| &**b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::msg::{Odometry, RobotTruth, Truth};

    fn truth(count: u32, x: f64) -> Truth {
        let mut t = Truth { count, ..Default::default() };
        for r in &mut t.robots[..count as usize] {
            *r = RobotTruth { p: [x, -x], active: 1, ..Default::default() };
        }
        t
    }

    #[test]
    fn a_copy_by_used_bytes_equals_the_whole_copy() {
        let mut dst = Box::new(Truth::default());
        let mut dirty = 0;
        // growing, shrinking (the stale entries are zeroed), growing again
        for (count, x) in [(3, 1.0), (7, 2.0), (2, 3.0), (0, 4.0), (5, 5.0)] {
            let src = truth(count, x);
            // SAFETY: a whole Truth; its bytes past `dirty` are zero (the test's own bookkeeping)
            let len = unsafe { copy_used(&mut *dst, &src, dirty) };
            assert_eq!(len, 40 + 72 * count as usize);
            assert_eq!(*dst, src, "count {count}");
            dirty = len;
        }
        // a stale high-water mark only costs zeroing
        let src = truth(1, 9.0);
        // SAFETY: as above (bytes past the full size: none)
        unsafe { copy_used(&mut *dst, &src, usize::MAX) };
        assert_eq!(*dst, src);
        let o = Odometry { p_hat: [1.0, 2.0], ..Default::default() };
        let mut d = Odometry::default();
        // SAFETY: a whole Odometry
        assert_eq!(unsafe { copy_used(&mut d, &o, 0) }, core::mem::size_of::<Odometry>());
        assert_eq!(d, o);
    }
}
