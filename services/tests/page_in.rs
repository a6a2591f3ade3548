//! The rings between the service's threads are paged in at start
//! (`gazecal_service::page_in`): every page of a ring's buffer is resident
//! before the hot path writes its first message. In a process of its own,
//! so that no other test's allocations share or return its memory.

use gazecal_ipc_types::{Payload, Watermark};
use gazecal_service::messages::Inbound;
use gazecal_service::{page_in, RING};

/// Pages of `bytes` at `start`, rounded out to whole pages: (resident
/// ones, all), from `mincore(2)`.
fn resident_pages(start: *const u8, bytes: usize) -> (usize, usize) {
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) } as usize;
    let first = start as usize / page;
    let pages = (start as usize + bytes).div_ceil(page) - first;
    let mut flags = vec![0u8; pages];
    // SAFETY: the range is memory this process has mapped (the ring's
    // buffer, rounded out to whole pages), and `flags` has one byte per
    // page of it.
    let rc = unsafe {
        libc::mincore(
            (first * page) as *mut libc::c_void,
            pages * page,
            flags.as_mut_ptr(),
        )
    };
    assert_eq!(rc, 0, "mincore: {}", std::io::Error::last_os_error());
    (flags.iter().filter(|&&f| f & 1 == 1).count(), pages)
}

/// Pages of the ring's own buffer (every slot free): (resident, all).
fn ring_resident(producer: &mut rtrb::Producer<Inbound>) -> (usize, usize) {
    let size = std::mem::size_of::<Inbound>();
    let mut chunk = producer.write_chunk_uninit(RING).expect("an empty ring");
    let (a, b) = chunk.as_mut_slices();
    let (mut resident, mut pages) = resident_pages(a.as_ptr().cast(), a.len() * size);
    if !b.is_empty() {
        let (r, p) = resident_pages(b.as_ptr().cast(), b.len() * size);
        (resident, pages) = (resident + r, pages + p);
    }
    // The chunk goes out of scope uncommitted: the ring stays empty.
    (resident, pages)
}

/// A ring of the service's size is paged in by `page_in` (every page of
/// its buffer resident) and left empty, with every slot free, in order
/// for the threads to use: nothing of the zeros it wrote is received.
#[test]
fn page_in_leaves_the_ring_resident_and_empty() {
    let (mut producer, mut consumer) = rtrb::RingBuffer::<Inbound>::new(RING);
    let (before, pages) = ring_resident(&mut producer);
    assert!(
        before < pages / 2,
        "{before} of {pages} pages resident before page_in"
    );
    page_in(&mut producer);
    let (after, _) = ring_resident(&mut producer);
    assert_eq!(after, pages, "pages resident after page_in");
    assert!(consumer.is_empty());
    assert_eq!(producer.slots(), RING);
    let mark = Watermark {
        t: 1.5,
        ..Watermark::ZEROED
    };
    assert!(producer.push(Inbound::Watermark(mark)).is_ok());
    assert!(matches!(consumer.pop(), Ok(Inbound::Watermark(m)) if m.t == 1.5));
}
