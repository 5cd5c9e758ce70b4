//! The replay buffer as skrl 1.4.3's `RandomMemory(memory_size, num_envs, replacement=True)`
//! (algo.md §2.2 S-3, G-1).
//!
//! `rows × num_envs` transitions, written one row (all envs of one timestep) at a time, FIFO;
//! the flat index of a transition is `row · num_envs + env` (time-major). Sampling draws
//! indices uniformly **with replacement** from `0..len()`, where `len()` is `rows · num_envs`
//! once the buffer has wrapped and `index · num_envs` before. Everything is f32 (rewards as
//! skrl's float32 tensors); the two done flags are packed into one byte.

use crate::base::codec::{Reader, Writer};
use crate::base::error::Result;

/// A sampled minibatch (`B` rows).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// States, `B × obs_dim`.
    pub obs: Vec<f32>,
    /// Actions taken, `B × A`.
    pub actions: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// Next states, `B × obs_dim` (the final observation where an episode ended).
    pub next_obs: Vec<f32>,
    /// Terminated flags.
    pub terminated: Vec<bool>,
    /// Truncated flags.
    pub truncated: Vec<bool>,
}

/// Magic of the replay section inside `ckpt-<k>.state`.
pub(crate) const REPLAY_MAGIC: &[u8; 8] = b"DBSACRB1";
/// Magic of the compact replay section: the position and the actions only (the other columns
/// are re-derived by stepping the env from a snapshot, [`crate::learn::sac::train`]).
pub(crate) const COMPACT_MAGIC: &[u8; 8] = b"DBSACRC1";

/// What a compact replay section holds.
pub(crate) struct CompactReplay {
    /// The next row to write.
    pub index: usize,
    /// Whether the buffer has wrapped.
    pub full: bool,
    /// The action rows in slot order, `[filled rows × N × A]`.
    pub actions: Vec<f32>,
}

/// Transitions `(s, a, r, s', terminated, truncated)`, time-major.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    num_envs: usize,
    rows: usize,
    obs_dim: usize,
    act_dim: usize,
    index: usize,
    full: bool,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    /// bit 0 terminated, bit 1 truncated.
    flags: Vec<u8>,
}

impl ReplayBuffer {
    /// An empty buffer of `rows` rows of `num_envs` transitions (memory grows as it fills).
    pub fn new(rows: usize, num_envs: usize, obs_dim: usize, act_dim: usize) -> Self {
        assert!(rows > 0 && num_envs > 0, "empty replay buffer");
        ReplayBuffer {
            num_envs,
            rows,
            obs_dim,
            act_dim,
            index: 0,
            full: false,
            obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            flags: Vec::new(),
        }
    }

    /// Transitions available for sampling (skrl's `L`).
    pub fn len(&self) -> usize {
        if self.full {
            self.rows * self.num_envs
        } else {
            self.index * self.num_envs
        }
    }
    /// True before the first row.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.rows * self.num_envs
    }

    /// Appends one row: `obs`/`next_obs` are `[N × obs_dim]`, `actions` `[N × act_dim]`,
    /// `rewards`, `terminated`, `truncated` one per env. Overwrites the oldest row when full.
    pub fn add_row(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        rewards: &[f32],
        next_obs: &[f32],
        terminated: &[bool],
        truncated: &[bool],
    ) {
        let (n, od, ad) = (self.num_envs, self.obs_dim, self.act_dim);
        assert_eq!(obs.len(), n * od);
        assert_eq!(next_obs.len(), n * od);
        assert_eq!(actions.len(), n * ad);
        assert!(rewards.len() == n && terminated.len() == n && truncated.len() == n);
        let flags = terminated
            .iter()
            .zip(truncated)
            .map(|(&te, &tr)| te as u8 | (tr as u8) << 1);
        if self.full || self.obs.len() > self.index * n * od {
            let i = self.index;
            self.obs[i * n * od..(i + 1) * n * od].copy_from_slice(obs);
            self.next_obs[i * n * od..(i + 1) * n * od].copy_from_slice(next_obs);
            self.actions[i * n * ad..(i + 1) * n * ad].copy_from_slice(actions);
            self.rewards[i * n..(i + 1) * n].copy_from_slice(rewards);
            for (d, f) in self.flags[i * n..(i + 1) * n].iter_mut().zip(flags) {
                *d = f;
            }
        } else {
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.actions.extend_from_slice(actions);
            self.rewards.extend_from_slice(rewards);
            self.flags.extend(flags);
        }
        self.index += 1;
        if self.index == self.rows {
            self.index = 0;
            self.full = true;
        }
    }

    /// The transitions at flat indices `idx` (each `< len()`), as a batch.
    pub fn gather(&self, idx: &[u64]) -> Batch {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let b = idx.len();
        let mut out = Batch {
            obs: Vec::with_capacity(b * od),
            actions: Vec::with_capacity(b * ad),
            rewards: Vec::with_capacity(b),
            next_obs: Vec::with_capacity(b * od),
            terminated: Vec::with_capacity(b),
            truncated: Vec::with_capacity(b),
        };
        for &i in idx {
            let i = i as usize;
            assert!(i < self.len(), "replay index {i} out of range");
            out.obs.extend_from_slice(&self.obs[i * od..(i + 1) * od]);
            out.actions
                .extend_from_slice(&self.actions[i * ad..(i + 1) * ad]);
            out.rewards.push(self.rewards[i]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * od..(i + 1) * od]);
            out.terminated.push(self.flags[i] & 1 != 0);
            out.truncated.push(self.flags[i] & 2 != 0);
        }
        out
    }

    /// Rows written and still held: the timesteps a compact state re-derives.
    pub fn filled_rows(&self) -> usize {
        if self.full {
            self.rows
        } else {
            self.index
        }
    }

    /// Bytes of the stored transitions in a checkpoint (f32 data plus one flag byte each).
    pub fn stored_bytes(&self) -> usize {
        4 * (self.obs.len() + self.next_obs.len() + self.actions.len() + self.rewards.len())
            + self.flags.len()
    }

    /// A section's magic, shape and position.
    fn put_header(&self, w: &mut Writer, magic: &[u8; 8]) {
        w.magic(magic);
        for x in [
            self.num_envs,
            self.rows,
            self.obs_dim,
            self.act_dim,
            self.index,
            self.full as usize,
        ] {
            w.u64(x as u64);
        }
    }

    /// Reads what follows a section's magic: checks the shape, returns `(index, full)`.
    fn get_position(&self, r: &mut Reader) -> Result<(usize, bool)> {
        let shape = [self.num_envs, self.rows, self.obs_dim, self.act_dim];
        for s in shape {
            if r.u64()? as usize != s {
                return Err(r.err("replay buffer shape differs"));
            }
        }
        let index = r.u64()? as usize;
        let full = r.u64()? != 0;
        Ok((index, full))
    }

    pub(crate) fn put(&self, w: &mut Writer) {
        self.put_header(w, REPLAY_MAGIC);
        w.buf.reserve(self.stored_bytes() + 64);
        w.f32s(&self.obs);
        w.f32s(&self.actions);
        w.f32s(&self.rewards);
        w.f32s(&self.next_obs);
        w.bytes(&self.flags);
    }

    /// Restores what `put` wrote into a buffer of the same shape (checked).
    pub(crate) fn get(&mut self, r: &mut Reader) -> Result<()> {
        let mut magic = [0u8; 8];
        for m in magic.iter_mut() {
            *m = r.u8()?;
        }
        if &magic != REPLAY_MAGIC {
            return Err(r.err("bad replay section"));
        }
        let (index, full) = self.get_position(r)?;
        let (obs, actions, rewards, next_obs) = (r.f32s()?, r.f32s()?, r.f32s()?, r.f32s()?);
        let flags = r.bytes()?.to_vec();
        let filled = if full { self.rows } else { index } * self.num_envs;
        if index >= self.rows
            || obs.len() != filled * self.obs_dim
            || next_obs.len() != filled * self.obs_dim
            || actions.len() != filled * self.act_dim
            || rewards.len() != filled
            || flags.len() != filled
        {
            return Err(r.err("replay buffer contents inconsistent"));
        }
        *self = ReplayBuffer {
            index,
            full,
            obs,
            actions,
            rewards,
            next_obs,
            flags,
            ..self.clone_shape()
        };
        Ok(())
    }

    /// Writes the compact section: shape, position and the actions (slot order).
    pub(crate) fn put_compact(&self, w: &mut Writer) {
        self.put_header(w, COMPACT_MAGIC);
        w.f32s(&self.actions);
    }

    /// Reads a section `put` or `put_compact` wrote for a buffer of this shape: the whole
    /// buffer (`Ok(None)`, restored into `self`) or a compact one (returned; `self` is then
    /// empty, positioned to be refilled oldest row first by [`ReplayBuffer::add_row`]).
    pub(crate) fn get_any(&mut self, r: &mut Reader) -> Result<Option<CompactReplay>> {
        let at = r.clone();
        let mut magic = [0u8; 8];
        for m in magic.iter_mut() {
            *m = r.u8()?;
        }
        if &magic != COMPACT_MAGIC {
            *r = at;
            return self.get(r).map(|()| None);
        }
        let (index, full) = self.get_position(r)?;
        let actions = r.f32s()?;
        let filled = if full { self.rows } else { index } * self.num_envs;
        if index >= self.rows || actions.len() != filled * self.act_dim {
            return Err(r.err("compact replay section inconsistent"));
        }
        let (n, od, ad) = (self.num_envs, self.obs_dim, self.act_dim);
        *self = self.clone_shape();
        if full {
            let t = self.rows * n;
            self.obs = vec![0.0; t * od];
            self.next_obs = vec![0.0; t * od];
            self.actions = vec![0.0; t * ad];
            self.rewards = vec![0.0; t];
            self.flags = vec![0; t];
            self.index = index;
            self.full = true;
        }
        Ok(Some(CompactReplay {
            index,
            full,
            actions,
        }))
    }

    fn clone_shape(&self) -> Self {
        ReplayBuffer::new(self.rows, self.num_envs, self.obs_dim, self.act_dim)
    }
}
