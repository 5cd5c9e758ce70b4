//! Observation noise: `[perturb]`'s Box–Muller noise and a randomised episode's drawn noise
//! (one ChaCha block a step), row by row and four rows at once, the same values either way.

use super::*;
use crate::flight::obs::OBS_BLOCK_OF;

impl DuctFlight {
    /// Adds `s`'s episode's observation noise to its row `obs`: a randomised episode's drawn
    /// σ ([`add_randomized_noise`](Self::add_randomized_noise)), else `[perturb]`'s
    /// ([`add_obs_noise`](Self::add_obs_noise)), else nothing.
    #[inline(always)]
    pub(super) fn add_noise_of(&self, s: &FlightState, obs: &mut [f32]) {
        match self.draw(s) {
            Some(d) => {
                if d.noise {
                    let key = crate::base::seed::chacha_key(s.key.master);
                    let mut n = [0.0f32; 16];
                    let w = crate::base::seed::block_at(noise_block(d, key, s.steps));
                    crate::base::seed::irwin_hall4_16(&w, &mut n);
                    add_randomized_noise(d, key, s.steps, &n, obs);
                }
            }
            None => {
                if let Some(std) = &self.obs_noise {
                    self.add_obs_noise(s, std, obs);
                }
            }
        }
    }

    /// [`add_noise_of`](Self::add_noise_of) of four rows (`obs` is `[4 × OBS_DIM]`), the
    /// randomised episodes' ChaCha blocks four at once: the same values row by row.
    pub(super) fn add_noise4(&self, st: &[FlightState], obs: &mut [f32]) {
        let draws: [Option<&EpisodeDraw>; LANES] =
            std::array::from_fn(|k| self.draw(&st[k]).filter(|d| d.noise));
        if draws.iter().all(Option::is_none) && self.obs_noise.is_none() {
            return;
        }
        // The ChaCha key of each lane's master seed: a batch's envs share one, made once.
        let mut keys = [[0u32; 8]; LANES];
        let mut last: Option<(u64, [u32; 8])> = None;
        for k in 0..LANES {
            if draws[k].is_some() {
                let m = st[k].key.master;
                let key = match last {
                    Some((m0, key)) if m0 == m => key,
                    _ => crate::base::seed::chacha_key(m),
                };
                last = Some((m, key));
                keys[k] = key;
            }
        }
        let normals = if draws.iter().any(Option::is_some) {
            let mut at = [crate::base::seed::BlockAt {
                key: [0; 8],
                stream: 0,
                block: 0,
            }; LANES];
            for k in 0..LANES {
                if let Some(d) = draws[k] {
                    at[k] = noise_block(d, keys[k], st[k].steps);
                }
            }
            crate::base::seed::irwin_hall4_block4(at)
        } else {
            [[0.0; 16]; LANES]
        };
        for (k, o) in obs.chunks_exact_mut(OBS_DIM).enumerate().take(LANES) {
            match draws[k] {
                Some(d) => add_randomized_noise(d, keys[k], st[k].steps, &normals[k], o),
                None if self.draw(&st[k]).is_none() => {
                    if let Some(std) = &self.obs_noise {
                        self.add_obs_noise(&st[k], std, o);
                    }
                }
                None => {}
            }
        }
    }

    /// Adds the observation noise of `s`'s episode at its step to `obs` (one row): σ_i·n_i with
    /// n the 20 standard normals at word `40·steps` of the episode's noise stream.
    fn add_obs_noise(&self, s: &FlightState, std: &[f64; OBS_DIM], obs: &mut [f32]) {
        let mut n = [0.0f32; OBS_DIM];
        s.key
            .stream(Component::ObsNoise, Component::EvalObsNoise)
            .at_word(40 * s.steps as u128)
            .fill_normal_f32(&mut n);
        for ((o, sd), x) in obs.iter_mut().zip(std).zip(n) {
            *o = (*o as f64 + sd * x as f64) as f32;
        }
    }
}

/// The ChaCha block of a randomised episode's noise at step `steps`: block `2·steps` of its
/// `RandomizeObsNoise` stream (`key`: [`chacha_key`](crate::base::seed::chacha_key) of the
/// episode's master seed).
#[inline(always)]
fn noise_block(d: &EpisodeDraw, key: [u32; 8], steps: u32) -> crate::base::seed::BlockAt {
    crate::base::seed::BlockAt {
        key,
        stream: d.noise_stream,
        block: 2 * steps as u64,
    }
}

/// The noise of a randomised training episode at step `steps` added to its row `obs`:
/// σ_i·n_i with n_i = [`irwin_hall4`](crate::base::seed::irwin_hall4) of word i of block
/// `2·steps` of the episode's `RandomizeObsNoise` stream (`normals`, values 0..16); values
/// 16..20 (the last action) from block `2·steps + 1`, drawn only where their σ is not 0. One
/// ChaCha block a step and no transcendental function, so the batch env keeps its speed.
#[inline(always)]
fn add_randomized_noise(
    d: &EpisodeDraw,
    key: [u32; 8],
    steps: u32,
    normals: &[f32; 16],
    obs: &mut [f32],
) {
    // σ per value from σ per block; fixed-size arrays and a plain loop, so it vectorises.
    let sd: [f64; 16] = std::array::from_fn(|i| d.obs_noise_std[OBS_BLOCK_OF[i]]);
    let row: &mut [f32; 16] = (&mut obs[..16]).try_into().expect("a row of 20");
    for i in 0..16 {
        row[i] = (row[i] as f64 + sd[i] * normals[i] as f64) as f32;
    }
    let tail = d.obs_noise_std[OBS_BLOCK_OF[16]];
    if tail != 0.0 {
        let mut at = noise_block(d, key, steps);
        at.block += 1;
        let w = crate::base::seed::block_at(at);
        for i in 16..OBS_DIM {
            let n = crate::base::seed::irwin_hall4(w[i - 16]);
            obs[i] = (obs[i] as f64 + tail * n as f64) as f32;
        }
    }
}
