//! Storage buffers reused across ops: a [`DeviceBuffer`] goes back to its
//! context's [`BufferPool`] when its last handle drops, and the next
//! tensor of the same byte size takes it instead of a new allocation.
//!
//! A reused buffer holds its last user's values. A tensor that must start
//! at zero ([`super::GpuContext::zeros`]) has its buffer cleared on the
//! device before any later work: the clears wait in a list that the next
//! submit records in a command buffer of its own, ahead of its work, in
//! the same queue submission (the queue runs them in that order). An
//! upload takes an uncleared buffer, since it overwrites all of it.

use std::collections::HashMap;
use std::ops::Deref;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

/// A storage buffer handle; clones share the buffer, and the last one
/// dropped returns it to the pool it came from (if any).
#[derive(Clone, Debug)]
pub struct DeviceBuffer(Arc<Pooled>);

#[derive(Debug)]
struct Pooled {
    buffer: wgpu::Buffer,
    pool: Weak<BufferPool>,
}

impl Drop for Pooled {
    fn drop(&mut self) {
        if let Some(pool) = self.pool.upgrade() {
            pool.put(self.buffer.clone());
        }
    }
}

impl Deref for DeviceBuffer {
    type Target = wgpu::Buffer;
    fn deref(&self) -> &wgpu::Buffer {
        &self.0.buffer
    }
}

impl DeviceBuffer {
    /// A buffer outside any pool (freed when dropped).
    pub fn unpooled(buffer: wgpu::Buffer) -> Self {
        Self(Arc::new(Pooled {
            buffer,
            pool: Weak::new(),
        }))
    }
}

/// Allocation counts of a [`BufferPool`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PoolStats {
    /// Buffers created on the device.
    pub created: u64,
    /// Requests served by a buffer from the pool.
    pub reused: u64,
    /// Bytes held by the pool's free buffers now.
    pub held_bytes: u64,
}

/// Free storage buffers by size, and the clears owed to reused ones.
#[derive(Debug)]
pub struct BufferPool {
    free: Mutex<HashMap<u64, Vec<wgpu::Buffer>>>,
    pending_clears: Mutex<Vec<wgpu::Buffer>>,
    held: AtomicU64,
    limit: u64,
    created: AtomicU64,
    reused: AtomicU64,
}

pub(crate) const USAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_SRC)
    .union(wgpu::BufferUsages::COPY_DST);

impl BufferPool {
    /// A pool that keeps at most `limit` bytes of free buffers.
    pub(crate) fn new(limit: u64) -> Arc<Self> {
        Arc::new(Self {
            free: Mutex::default(),
            pending_clears: Mutex::default(),
            held: AtomicU64::new(0),
            limit,
            created: AtomicU64::new(0),
            reused: AtomicU64::new(0),
        })
    }

    /// A buffer of `size` bytes: a free one of that size, else a new one
    /// (zero-filled by wgpu). `zeroed`: a reused buffer is cleared before
    /// the next submitted work.
    pub(crate) fn take(
        self: &Arc<Self>,
        device: &wgpu::Device,
        size: u64,
        zeroed: bool,
    ) -> DeviceBuffer {
        let reused = self
            .free
            .lock()
            .ok()
            .and_then(|mut f| f.get_mut(&size).and_then(Vec::pop));
        let buffer = match reused {
            Some(b) => {
                self.held.fetch_sub(size, Ordering::Relaxed);
                self.reused.fetch_add(1, Ordering::Relaxed);
                if zeroed {
                    match self.pending_clears.lock() {
                        Ok(mut p) => p.push(b.clone()),
                        Err(p) => p.into_inner().push(b.clone()),
                    }
                }
                b
            }
            None => {
                self.created.fetch_add(1, Ordering::Relaxed);
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("l2m-nn tensor"),
                    size,
                    usage: USAGE,
                    mapped_at_creation: false,
                })
            }
        };
        DeviceBuffer(Arc::new(Pooled {
            buffer,
            pool: Arc::downgrade(self),
        }))
    }

    fn put(&self, buffer: wgpu::Buffer) {
        let size = buffer.size();
        if self.held.load(Ordering::Relaxed) + size > self.limit {
            return; // dropped: freed by wgpu
        }
        if let Ok(mut f) = self.free.lock() {
            self.held.fetch_add(size, Ordering::Relaxed);
            f.entry(size).or_default().push(buffer);
        }
    }

    /// Submits `work` after the clears owed so far, in one submission. The
    /// list stays locked until the submission is queued, so no other
    /// thread's work can be queued between a clear being taken and being
    /// submitted (its own work would then run before the clear it needs
    /// done, or after a clear that wipes it).
    pub(crate) fn submit_after_clears(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        work: Option<wgpu::CommandBuffer>,
    ) {
        let mut owed = match self.pending_clears.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        let clears = (!owed.is_empty()).then(|| {
            let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("l2m-nn clears"),
            });
            for b in owed.drain(..) {
                enc.clear_buffer(&b, 0, None);
            }
            enc.finish()
        });
        if clears.is_some() || work.is_some() {
            queue.submit(clears.into_iter().chain(work));
        }
        drop(owed);
    }

    /// Drops every free buffer.
    pub(crate) fn trim(&self) {
        if let Ok(mut f) = self.free.lock() {
            f.clear();
            self.held.store(0, Ordering::Relaxed);
        }
    }

    /// The counts so far.
    pub(crate) fn stats(&self) -> PoolStats {
        PoolStats {
            created: self.created.load(Ordering::Relaxed),
            reused: self.reused.load(Ordering::Relaxed),
            held_bytes: self.held.load(Ordering::Relaxed),
        }
    }
}
