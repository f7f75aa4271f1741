//! A generic slot pool: a fixed number of equal slots holding items by key,
//! with least-recently-used eviction, pinning and a frame clock. Residency
//! keeps (level, brick) keys in it for the brick pool; the deep-shadow-map
//! node bricks will keep their own keys in another. It holds no GPU memory:
//! the owner maps slot `s` to bytes `s * slot_bytes` of its buffer.

use std::collections::HashMap;
use std::hash::Hash;

pub struct SlotPool<K> {
    owner: Vec<Option<K>>,
    used: Vec<u64>,
    pinned: Vec<bool>,
    resident: HashMap<K, usize>,
    frame: u64,
    evictions: u64,
}

/// Slots of `slot_bytes` that fit `budget` bytes.
pub fn slots_for_budget(budget: u64, slot_bytes: usize) -> usize {
    (budget / slot_bytes.max(1) as u64) as usize
}

impl<K: Copy + Eq + Hash> SlotPool<K> {
    /// `slots` free slots.
    pub fn new(slots: usize) -> Self {
        SlotPool {
            owner: vec![None; slots],
            used: vec![0; slots],
            pinned: vec![false; slots],
            resident: HashMap::new(),
            frame: 0,
            evictions: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.owner.len()
    }

    pub fn is_empty(&self) -> bool {
        self.owner.is_empty()
    }

    /// Empties the pool and gives it `slots` slots (the clock and the
    /// eviction count go on).
    pub fn reset(&mut self, slots: usize) {
        self.owner = vec![None; slots];
        self.used = vec![0; slots];
        self.pinned = vec![false; slots];
        self.resident.clear();
    }

    /// Advances the frame clock: slots used before now may be evicted.
    pub fn next_frame(&mut self) {
        self.frame += 1;
    }

    /// A free slot.
    pub fn free_slot(&self) -> Option<usize> {
        self.owner.iter().position(|o| o.is_none())
    }

    /// A free slot, or else the least recently used slot that is neither
    /// pinned nor used in the current frame.
    pub fn take_slot(&self) -> Option<usize> {
        self.free_slot().or_else(|| {
            (0..self.len())
                .filter(|&s| !self.pinned[s] && self.used[s] < self.frame)
                .min_by_key(|&s| self.used[s])
        })
    }

    /// Puts `key` into slot `s` (evicting what was there), used now.
    pub fn place(&mut self, s: usize, key: K, pinned: bool) {
        self.evict(s);
        self.owner[s] = Some(key);
        self.used[s] = self.frame;
        self.pinned[s] = pinned;
        self.resident.insert(key, s);
    }

    /// Frees slot `s`.
    pub fn evict(&mut self, s: usize) {
        if let Some(k) = self.owner[s].take() {
            self.resident.remove(&k);
            self.evictions += 1;
        }
        self.pinned[s] = false;
    }

    /// Frees every slot whose key `keep` rejects.
    pub fn release(&mut self, keep: impl Fn(K) -> bool) {
        for s in 0..self.len() {
            if let Some(k) = self.owner[s] {
                if !keep(k) {
                    self.evict(s);
                }
            }
        }
    }

    pub fn slot_of(&self, key: &K) -> Option<usize> {
        self.resident.get(key).copied()
    }

    pub fn contains(&self, key: &K) -> bool {
        self.resident.contains_key(key)
    }

    /// Marks slot `s` used in the current frame.
    pub fn touch(&mut self, s: usize) {
        self.used[s] = self.frame;
    }

    /// Makes slot `s` the first to go (e.g. hidden behind opaque content).
    pub fn age(&mut self, s: usize) {
        self.used[s] = 0;
    }

    pub fn set_pinned(&mut self, s: usize, pinned: bool) {
        self.pinned[s] = pinned;
    }

    pub fn is_pinned(&self, s: usize) -> bool {
        self.pinned[s]
    }

    pub fn pinned_count(&self) -> usize {
        self.pinned.iter().filter(|&&p| p).count()
    }

    pub fn owner(&self, s: usize) -> Option<K> {
        self.owner[s]
    }

    /// Each slot's key, or None for a free slot.
    pub fn owners(&self) -> impl Iterator<Item = Option<K>> + '_ {
        self.owner.iter().copied()
    }

    /// Occupied slots.
    pub fn occupied(&self) -> usize {
        self.resident.len()
    }

    /// Items evicted so far (to make room or released).
    pub fn evictions(&self) -> u64 {
        self.evictions
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lru_pinning_and_the_current_frame() {
        let mut p: SlotPool<u32> = SlotPool::new(3);
        for k in 0..3 {
            let s = p.take_slot().unwrap();
            p.place(s, k, k == 0);
        }
        // Everything was used this frame: nothing may go.
        assert_eq!(p.take_slot(), None);
        p.next_frame();
        let s1 = p.slot_of(&1).unwrap();
        p.touch(s1);
        // 0 is pinned, 1 used this frame: 2 goes.
        let s = p.take_slot().unwrap();
        assert_eq!(p.owner(s), Some(2));
        p.place(s, 7, false);
        assert!(!p.contains(&2) && p.contains(&7));
        assert_eq!(p.evictions(), 1);
        p.next_frame();
        let s7 = p.slot_of(&7).unwrap();
        p.touch(s7);
        // Aged slots go first.
        p.age(p.slot_of(&1).unwrap());
        assert_eq!(p.owner(p.take_slot().unwrap()), Some(1));
        p.release(|k| k == 0);
        assert_eq!(p.occupied(), 1);
        assert_eq!(slots_for_budget(100, 30), 3);
    }
}
