//! Who is being served: per-user slots created on a user's first frame,
//! expired after an idle time or an explicit leave, refused beyond a
//! configured capacity.
//!
//! Slots are small integers so that the hot path finds a user's parameters
//! by index; a slot's `generation` changes whenever it is given to another
//! user, so late parameter updates for a departed user are never applied to
//! the next one.
//!
//! Keys are hashed with foldhash (randomly seeded per process), not the
//! standard SipHash: the lookup runs for every frame, and a 32-byte key
//! costs SipHash several times what it costs foldhash. The keys come from
//! local publishers and the table never holds more than `capacity` users,
//! so the weaker flooding resistance bounds a hostile publisher to slower
//! lookups within that capacity.

use foldhash::HashMap;

/// Fixed-size user key (the IPC id bytes).
pub type UserKey = [u8; 32];

/// A slot index and the generation it was handed out with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SlotRef {
    /// Index into per-user tables.
    pub index: u32,
    /// Incremented each time the slot changes hands.
    pub generation: u32,
}

/// The outcome of looking a user up on one of their frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lookup {
    /// A known user.
    Known(SlotRef),
    /// A new user, now given this slot.
    Joined(SlotRef),
    /// A new user, refused: every slot is taken.
    Refused,
}

#[derive(Debug, Clone)]
struct Slot {
    key: Option<UserKey>,
    generation: u32,
    last_seen: f64,
}

/// The per-user slots (see the module doc).
#[derive(Debug, Clone)]
pub struct Registry {
    by_key: HashMap<UserKey, u32>,
    slots: Vec<Slot>,
    free: Vec<u32>,
    idle_timeout: f64,
}

impl Registry {
    /// Room for `capacity` users at once; a user unseen for `idle_timeout`
    /// seconds (wall time) is expired. Everything is allocated here, so
    /// joining and leaving never allocate.
    pub fn new(capacity: usize, idle_timeout: f64) -> Self {
        let capacity = capacity.max(1);
        Registry {
            by_key: HashMap::with_capacity_and_hasher(capacity, Default::default()),
            slots: (0..capacity)
                .map(|_| Slot {
                    key: None,
                    generation: 0,
                    last_seen: 0.0,
                })
                .collect(),
            free: (0..capacity as u32).rev().collect(),
            idle_timeout,
        }
    }

    /// Maximum number of users at once.
    pub fn capacity(&self) -> usize {
        self.slots.len()
    }

    /// Users currently served.
    pub fn len(&self) -> usize {
        self.by_key.len()
    }

    /// True when nobody is served.
    pub fn is_empty(&self) -> bool {
        self.by_key.is_empty()
    }

    /// Finds or admits the user of a frame seen at wall time `now`.
    pub fn lookup(&mut self, key: &UserKey, now: f64) -> Lookup {
        if let Some(&index) = self.by_key.get(key) {
            let slot = &mut self.slots[index as usize];
            slot.last_seen = now;
            return Lookup::Known(SlotRef {
                index,
                generation: slot.generation,
            });
        }
        let Some(index) = self.free.pop() else {
            return Lookup::Refused;
        };
        let slot = &mut self.slots[index as usize];
        slot.key = Some(*key);
        slot.generation = slot.generation.wrapping_add(1);
        slot.last_seen = now;
        self.by_key.insert(*key, index);
        Lookup::Joined(SlotRef {
            index,
            generation: slot.generation,
        })
    }

    /// The slot of a user, if served.
    pub fn get(&self, key: &UserKey) -> Option<SlotRef> {
        let index = *self.by_key.get(key)?;
        Some(SlotRef {
            index,
            generation: self.slots[index as usize].generation,
        })
    }

    /// The user holding a slot, if any.
    pub fn key_of(&self, index: u32) -> Option<&UserKey> {
        self.slots.get(index as usize)?.key.as_ref()
    }

    /// An explicit leave; returns the slot freed.
    pub fn leave(&mut self, key: &UserKey) -> Option<SlotRef> {
        let index = self.by_key.remove(key)?;
        let slot = &mut self.slots[index as usize];
        slot.key = None;
        self.free.push(index);
        Some(SlotRef {
            index,
            generation: slot.generation,
        })
    }

    /// Expires every user idle for longer than the timeout at `now`, calling
    /// `on_expired` with each freed slot and key.
    pub fn expire(&mut self, now: f64, mut on_expired: impl FnMut(SlotRef, UserKey)) {
        for index in 0..self.slots.len() {
            let slot = &self.slots[index];
            let Some(key) = slot.key else { continue };
            if now - slot.last_seen > self.idle_timeout {
                if let Some(freed) = self.leave(&key) {
                    on_expired(freed, key);
                }
            }
        }
    }

    /// Every served user with their slot.
    pub fn users(&self) -> impl Iterator<Item = (&UserKey, SlotRef)> + '_ {
        self.by_key.iter().map(|(key, &index)| {
            (
                key,
                SlotRef {
                    index,
                    generation: self.slots[index as usize].generation,
                },
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(n: u8) -> UserKey {
        let mut k = [0u8; 32];
        k[0] = n;
        k
    }

    #[test]
    fn join_refuse_leave_and_expire() {
        let mut r = Registry::new(2, 5.0);
        let Lookup::Joined(a) = r.lookup(&key(1), 0.0) else {
            panic!()
        };
        assert_eq!(r.lookup(&key(1), 1.0), Lookup::Known(a));
        let Lookup::Joined(b) = r.lookup(&key(2), 1.0) else {
            panic!()
        };
        assert_ne!(a.index, b.index);
        assert_eq!(r.lookup(&key(3), 1.0), Lookup::Refused);
        assert_eq!(r.leave(&key(1)), Some(a));
        let Lookup::Joined(c) = r.lookup(&key(3), 2.0) else {
            panic!()
        };
        assert_eq!(c.index, a.index, "the freed slot is reused");
        assert_ne!(c.generation, a.generation, "with a new generation");
        let mut expired = Vec::new();
        r.expire(6.5, |slot, k| expired.push((slot, k[0])));
        assert_eq!(
            expired,
            vec![(b, 2)],
            "user 2 was last seen at 1.0; user 3 at 2.0"
        );
        assert_eq!(r.len(), 1);
        assert_eq!(r.get(&key(3)), Some(c));
    }
}
