//! Seed-addressed random streams.
//!
//! One master seed per run. Every random draw comes from a [`Stream`] addressed by
//! `(component, env index, episode index)`: a ChaCha8 generator keyed by the master seed
//! (`seed_from_u64`) whose 64-bit stream id packs the address as
//! `component << 56 | env << 40 | episode` (env < 2^16, episode < 2^40). A stream's values
//! are a pure function of its address, so drawing more from one stream never changes another.
//!
//! Only `u32`/`u64` and floats built from them are drawn (never `usize`), and Gaussians use a
//! hand-written Box–Muller transform with `libm`, so no distribution crate can change a number.

use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};

/// The named consumers of randomness. The discriminant is part of the stream address:
/// never renumber an existing variant (that changes every number it draws).
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Component {
    /// Training ducts: env index = batch slot, episode = that slot's episode counter.
    DuctGen = 1,
    /// Initial state perturbations of training episodes.
    InitState = 2,
    /// Network initialisation (env = network id, episode = 0).
    PolicyInit = 3,
    /// Exploration noise of the policy (env = batch slot, episode = update or step index).
    ActionSample = 4,
    /// PPO minibatch shuffling (episode = update index).
    Minibatch = 5,
    /// SAC replay sampling (episode = gradient step index).
    ReplaySample = 6,
    /// Evaluation ducts (env = 0, episode = evaluation episode index).
    EvalDuct = 7,
    /// Evaluation initial states.
    EvalInit = 8,
    /// Random actions (benchmarks, SAC warm-up).
    RandomAction = 9,
    /// Bootstrap resampling in the reports' statistics.
    Bootstrap = 10,
    /// Free stream for tests and toy tasks.
    Test = 11,
    /// Observation noise of training episodes (`[perturb]`); word position = step × 40.
    ObsNoise = 12,
    /// Observation noise of evaluation episodes.
    EvalObsNoise = 13,
    /// Domain randomisation draws of training episodes (`[randomize]`; env = batch slot,
    /// episode = that slot's episode counter).
    Randomize = 14,
    /// Observation noise of randomised training episodes (`[randomize]`); blocks 2·step and
    /// 2·step + 1 ([`block`]).
    RandomizeObsNoise = 15,
}

/// The address of one stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StreamId {
    /// What consumes the stream.
    pub component: Component,
    /// Env (batch slot) index, < 2^16.
    pub env: u32,
    /// Episode (or update / step) index, < 2^40.
    pub episode: u64,
}

/// Episode indices a stream address holds: `0..2^40`.
pub const MAX_EPISODES: u64 = 1 << 40;

impl StreamId {
    /// Packs the address into ChaCha's 64-bit stream id: `component << 56 | env << 40 | episode`.
    ///
    /// # Panics
    /// If `env >= 2^16` or `episode >= 2^40` (the address would alias another stream).
    pub fn pack(self) -> u64 {
        assert!(
            self.env < (1 << 16),
            "env index {} out of range (< 65536)",
            self.env
        );
        assert!(
            self.episode < MAX_EPISODES,
            "episode index {} out of range (< 2^40)",
            self.episode
        );
        ((self.component as u64) << 56) | ((self.env as u64) << 40) | self.episode
    }
}

/// A deterministic random stream. Construct only with [`stream`] or [`Stream::new`].
#[derive(Clone, Debug)]
pub struct Stream {
    rng: ChaCha8Rng,
}

/// The stream at `(component, env, episode)` under `master`.
pub fn stream(master: u64, component: Component, env: u32, episode: u64) -> Stream {
    Stream::new(
        master,
        StreamId {
            component,
            env,
            episode,
        },
    )
}

impl Stream {
    /// The stream at `id` under master seed `master`, positioned at its first word.
    pub fn new(master: u64, id: StreamId) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(master);
        rng.set_stream(id.pack());
        rng.set_word_pos(0);
        Stream { rng }
    }

    /// This stream moved to 32-bit word `pos` (ChaCha's counter: random access, so a draw
    /// addressed by a step index needs no state carried between steps).
    pub fn at_word(mut self, pos: u128) -> Stream {
        self.rng.set_word_pos(pos);
        self
    }

    /// Next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        self.rng.next_u32()
    }

    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.rng.next_u64()
    }

    /// Uniform in [0, 1) with 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in the open interval (0, 1) with 52 random bits: `(k + 0.5)·2⁻⁵²`, never 0 nor 1
    /// (safe for `ln`; every value is exactly representable).
    #[inline]
    pub fn uniform_open(&mut self) -> f64 {
        ((self.next_u64() >> 12) as f64 + 0.5) * (1.0 / (1u64 << 52) as f64)
    }

    /// Uniform in [lo, hi).
    #[inline]
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform in [lo, hi) as f32 (24 random bits).
    #[inline]
    pub fn range_f32(&mut self, lo: f32, hi: f32) -> f32 {
        let u = (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32);
        lo + (hi - lo) * u
    }

    /// Uniform integer in [0, n) by Lemire's widening multiply with rejection (unbiased).
    ///
    /// # Panics
    /// If `n == 0`.
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0)");
        loop {
            let x = self.next_u64();
            let m = (x as u128) * (n as u128);
            let lo = m as u64;
            if lo >= n.wrapping_neg() % n {
                return (m >> 64) as u64;
            }
        }
    }

    /// Standard normal N(0, 1) by Box–Muller (one value per two uniforms; the second is
    /// discarded so that the number of words consumed per draw is fixed).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform_open();
        let u2 = self.uniform();
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(core::f64::consts::TAU * u2)
    }

    /// Fills `out` with standard normals as f32, two per Box–Muller pair (cos and sin branch).
    pub fn fill_normal_f32(&mut self, out: &mut [f32]) {
        let mut chunks = out.chunks_exact_mut(2);
        for pair in &mut chunks {
            let u1 = self.uniform_open();
            let u2 = self.uniform();
            let r = libm::sqrt(-2.0 * libm::log(u1));
            let t = core::f64::consts::TAU * u2;
            pair[0] = (r * libm::cos(t)) as f32;
            pair[1] = (r * libm::sin(t)) as f32;
        }
        for x in chunks.into_remainder() {
            *x = self.normal() as f32;
        }
    }
}

/// ChaCha's constant row ("expand 32-byte k").
const CHACHA_CONST: [u32; 4] = [0x6170_7865, 0x3320_646e, 0x7962_2d32, 0x6b20_6574];

/// The key `ChaCha8Rng::seed_from_u64(master)` uses: rand_core's PCG32 expansion of `master`
/// into eight words.
pub fn chacha_key(master: u64) -> [u32; 8] {
    const MUL: u64 = 6364136223846793005;
    const INC: u64 = 11634580027462260723;
    let mut state = master;
    std::array::from_fn(|_| {
        state = state.wrapping_mul(MUL).wrapping_add(INC);
        let xorshifted = (((state >> 18) ^ state) >> 27) as u32;
        xorshifted.rotate_right((state >> 59) as u32)
    })
}

/// Where one ChaCha block comes from: the key ([`chacha_key`] of the master seed), the stream
/// (its packed [`StreamId`]) and the block index within it.
#[derive(Clone, Copy, Debug)]
pub struct BlockAt {
    /// [`chacha_key`] of the master seed.
    pub key: [u32; 8],
    /// [`StreamId::pack`].
    pub stream: u64,
    /// Block index (words `16·block ..`).
    pub block: u64,
}

/// ChaCha8 (4 double rounds) of `L` blocks at once, lane by lane (the same operations per
/// lane, so every `L` gives each block's words; written over lanes so it vectorises).
#[inline(always)]
fn chacha8_lanes<const L: usize>(at: [BlockAt; L]) -> [[u32; 16]; L] {
    let init: [[u32; L]; 16] = std::array::from_fn(|w| {
        std::array::from_fn(|l| {
            let a = &at[l];
            match w {
                0..=3 => CHACHA_CONST[w],
                4..=11 => a.key[w - 4],
                12 => a.block as u32,
                13 => (a.block >> 32) as u32,
                14 => a.stream as u32,
                _ => (a.stream >> 32) as u32,
            }
        })
    });
    let mut x = init;
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // the lane index addresses four rows at once
    fn qr<const L: usize>(x: &mut [[u32; L]; 16], a: usize, b: usize, c: usize, d: usize) {
        for l in 0..L {
            x[a][l] = x[a][l].wrapping_add(x[b][l]);
            x[d][l] = (x[d][l] ^ x[a][l]).rotate_left(16);
            x[c][l] = x[c][l].wrapping_add(x[d][l]);
            x[b][l] = (x[b][l] ^ x[c][l]).rotate_left(12);
            x[a][l] = x[a][l].wrapping_add(x[b][l]);
            x[d][l] = (x[d][l] ^ x[a][l]).rotate_left(8);
            x[c][l] = x[c][l].wrapping_add(x[d][l]);
            x[b][l] = (x[b][l] ^ x[c][l]).rotate_left(7);
        }
    }
    for _ in 0..4 {
        qr(&mut x, 0, 4, 8, 12);
        qr(&mut x, 1, 5, 9, 13);
        qr(&mut x, 2, 6, 10, 14);
        qr(&mut x, 3, 7, 11, 15);
        qr(&mut x, 0, 5, 10, 15);
        qr(&mut x, 1, 6, 11, 12);
        qr(&mut x, 2, 7, 8, 13);
        qr(&mut x, 3, 4, 9, 14);
    }
    std::array::from_fn(|l| std::array::from_fn(|w| x[w][l].wrapping_add(init[w][l])))
}

/// Words `16·block .. 16·block + 16` of the stream at `id` under `master` (the same words as
/// [`Stream::new`]`(master, id).at_word(16·block)` draws), computed alone: one ChaCha8 block,
/// for a draw that needs a few words at a random position and would otherwise pay for the
/// four blocks a [`Stream`] fills at once.
pub fn block(master: u64, id: StreamId, block: u64) -> [u32; 16] {
    block_at(BlockAt {
        key: chacha_key(master),
        stream: id.pack(),
        block,
    })
}

/// [`block`] at a [`BlockAt`].
pub fn block_at(at: BlockAt) -> [u32; 16] {
    chacha8_lanes([at])[0]
}

/// [`block`] of four addresses at once (SIMD lanes): each the words `block` gives (integer
/// arithmetic: the same words on every path).
pub fn block4(at: [BlockAt; 4]) -> [[u32; 16]; 4] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        block4_avx2(at)
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        chacha8_lanes(at)
    }
}

/// [`chacha8_lanes`] of four blocks in AVX2 registers (x86-64-v3 builds), a block's four rows
/// in one half of four registers (two blocks per register set, the diagonal rounds by word
/// shuffles within each half): half the instructions of one register per word. The two sets
/// run interleaved, so each round's dependency chain has the other's work beside it. Returns
/// `[set][row]`: row `r` of set `p` holds words `4r..4r+4` of block `2p` (low half) and of
/// block `2p + 1` (high half).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn chacha4_rows_avx2(at: &[BlockAt; 4]) -> [[std::arch::x86_64::__m256i; 4]; 2] {
    use std::arch::x86_64::*;
    // SAFETY: AVX2 is enabled at compile time (cfg); no memory is read or written.
    unsafe {
        let row = |w: [[u32; 4]; 2]| -> __m256i {
            _mm256_setr_epi32(
                w[0][0] as i32,
                w[0][1] as i32,
                w[0][2] as i32,
                w[0][3] as i32,
                w[1][0] as i32,
                w[1][1] as i32,
                w[1][2] as i32,
                w[1][3] as i32,
            )
        };
        let d_of = |a: &BlockAt| {
            [
                a.block as u32,
                (a.block >> 32) as u32,
                a.stream as u32,
                (a.stream >> 32) as u32,
            ]
        };
        let key_lo = |a: &BlockAt| [a.key[0], a.key[1], a.key[2], a.key[3]];
        let key_hi = |a: &BlockAt| [a.key[4], a.key[5], a.key[6], a.key[7]];
        let r16 = _mm256_setr_epi8(
            2, 3, 0, 1, 6, 7, 4, 5, 10, 11, 8, 9, 14, 15, 12, 13, 2, 3, 0, 1, 6, 7, 4, 5, 10, 11,
            8, 9, 14, 15, 12, 13,
        );
        let r8 = _mm256_setr_epi8(
            3, 0, 1, 2, 7, 4, 5, 6, 11, 8, 9, 10, 15, 12, 13, 14, 3, 0, 1, 2, 7, 4, 5, 6, 11, 8, 9,
            10, 15, 12, 13, 14,
        );
        let k = row([CHACHA_CONST, CHACHA_CONST]);
        let init: [[__m256i; 4]; 2] = std::array::from_fn(|pair| {
            let (p, q) = (&at[2 * pair], &at[2 * pair + 1]);
            [
                k,
                row([key_lo(p), key_lo(q)]),
                row([key_hi(p), key_hi(q)]),
                row([d_of(p), d_of(q)]),
            ]
        });
        let mut x = init;
        macro_rules! half {
            ($s:expr) => {{
                let [a, b, c, d] = &mut x[$s];
                *a = _mm256_add_epi32(*a, *b);
                *d = _mm256_shuffle_epi8(_mm256_xor_si256(*d, *a), r16);
                *c = _mm256_add_epi32(*c, *d);
                let t = _mm256_xor_si256(*b, *c);
                *b = _mm256_or_si256(_mm256_slli_epi32::<12>(t), _mm256_srli_epi32::<20>(t));
                *a = _mm256_add_epi32(*a, *b);
                *d = _mm256_shuffle_epi8(_mm256_xor_si256(*d, *a), r8);
                *c = _mm256_add_epi32(*c, *d);
                let t = _mm256_xor_si256(*b, *c);
                *b = _mm256_or_si256(_mm256_slli_epi32::<7>(t), _mm256_srli_epi32::<25>(t));
            }};
        }
        macro_rules! turn {
            ($s:expr, $b:literal, $c:literal, $d:literal) => {{
                let [_, b, c, d] = &mut x[$s];
                *b = _mm256_shuffle_epi32::<$b>(*b);
                *c = _mm256_shuffle_epi32::<$c>(*c);
                *d = _mm256_shuffle_epi32::<$d>(*d);
            }};
        }
        for _ in 0..4 {
            half!(0);
            half!(1);
            // Diagonals into columns: row b by one word, c by two, d by three.
            turn!(0, 0x39, 0x4e, 0x93);
            turn!(1, 0x39, 0x4e, 0x93);
            half!(0);
            half!(1);
            turn!(0, 0x93, 0x4e, 0x39);
            turn!(1, 0x93, 0x4e, 0x39);
        }
        std::array::from_fn(|p| std::array::from_fn(|r| _mm256_add_epi32(x[p][r], init[p][r])))
    }
}

/// Splits [`chacha4_rows_avx2`]-layout registers (8 lanes of `T` each) into four blocks.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn unrows<T: Copy + Default>(rows: [[[T; 8]; 4]; 2]) -> [[T; 16]; 4] {
    let mut out = [[T::default(); 16]; 4];
    for (pair, set) in rows.iter().enumerate() {
        for (r, w) in set.iter().enumerate() {
            out[2 * pair][4 * r..4 * r + 4].copy_from_slice(&w[..4]);
            out[2 * pair + 1][4 * r..4 * r + 4].copy_from_slice(&w[4..]);
        }
    }
    out
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn block4_avx2(at: [BlockAt; 4]) -> [[u32; 16]; 4] {
    use std::arch::x86_64::*;
    let rows = chacha4_rows_avx2(&at);
    // SAFETY: AVX2 is enabled at compile time (cfg); each store is of a local 8-word array.
    unrows(rows.map(|set| {
        set.map(|v| {
            let mut w = [0u32; 8];
            unsafe { _mm256_storeu_si256(w.as_mut_ptr() as *mut __m256i, v) };
            w
        })
    }))
}

/// [`irwin_hall4_16`] of each of the four blocks [`block4`] gives, computed in the blocks'
/// registers: the same values (each sum of four bytes is exact in f32, then one subtraction
/// and one rounded product, as in [`irwin_hall4`]).
pub fn irwin_hall4_block4(at: [BlockAt; 4]) -> [[f32; 16]; 4] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        let rows = chacha4_rows_avx2(&at);
        // SAFETY: AVX2 is enabled at compile time (cfg); each store is of a local 8-value
        // array.
        unsafe {
            let ones8 = _mm256_set1_epi8(1);
            let ones16 = _mm256_set1_epi16(1);
            let (off, scale) = (_mm256_set1_ps(510.0), _mm256_set1_ps(IRWIN_HALL4_SCALE));
            unrows(rows.map(|set| {
                set.map(|v| {
                    // Bytes as unsigned times 1, pairs summed (≤ 510), then pairs of those.
                    let pairs = _mm256_maddubs_epi16(v, ones8);
                    let sum = _mm256_madd_epi16(pairs, ones16);
                    let x = _mm256_mul_ps(_mm256_sub_ps(_mm256_cvtepi32_ps(sum), off), scale);
                    let mut w = [0f32; 8];
                    _mm256_storeu_ps(w.as_mut_ptr(), x);
                    w
                })
            }))
        }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        chacha8_lanes(at).map(|w| {
            let mut n = [0f32; 16];
            irwin_hall4_16(&w, &mut n);
            n
        })
    }
}

/// [`irwin_hall4`]'s scale: bytes b as uniforms (b + 1/2)/256, mean 1/2 and variance
/// (256² − 1)/(12·256²) each, so 1 / (256 · sqrt(4 · (256² − 1) / (12 · 256²))).
const IRWIN_HALL4_SCALE: f32 = 0.006_765_875;

/// An approximately standard normal value from one 32-bit word: the sum of its four bytes as
/// uniforms on (0, 1) (Irwin–Hall, n = 4), centred and scaled to variance 1 (excess kurtosis
/// −0.3, within ±3.451). No transcendental function: for noise whose tails do not matter.
#[inline(always)]
pub fn irwin_hall4(w: u32) -> f32 {
    const SCALE: f32 = IRWIN_HALL4_SCALE;
    let sum = (w & 0xff) + ((w >> 8) & 0xff) + ((w >> 16) & 0xff) + (w >> 24);
    // Σ (b_i + 1/2) − 4·128, in units of 1/256: sum + 2 − 512.
    (sum as f32 - 510.0) * SCALE
}

/// [`irwin_hall4`] of 16 words (one ChaCha block), written to vectorise: the same values.
#[inline(always)]
pub fn irwin_hall4_16(w: &[u32; 16], out: &mut [f32; 16]) {
    const SCALE: f32 = IRWIN_HALL4_SCALE;
    for i in 0..16 {
        let x = w[i];
        let sum = (x & 0xff) + ((x >> 8) & 0xff) + ((x >> 16) & 0xff) + (x >> 24);
        out[i] = (sum as f32 - 510.0) * SCALE;
    }
}

#[cfg(test)]
mod block_tests {
    use super::*;

    #[test]
    fn a_block_is_the_streams_words_at_its_position() {
        for (master, env, episode, b) in [
            (0u64, 0u32, 0u64, 0u64),
            (20250822, 3, 17, 5),
            (u64::MAX, 65535, (1 << 40) - 1, (1 << 33) + 7),
            (7, 12, 99, 1234567),
        ] {
            let id = StreamId {
                component: Component::RandomizeObsNoise,
                env,
                episode,
            };
            let mut s = Stream::new(master, id).at_word(16 * b as u128);
            let want: Vec<u32> = (0..16).map(|_| s.next_u32()).collect();
            assert_eq!(
                block(master, id, b).to_vec(),
                want,
                "{master} {env} {episode} {b}"
            );
        }
        // Four at once: each lane its own block.
        let at: [BlockAt; 4] = std::array::from_fn(|l| BlockAt {
            key: chacha_key(l as u64 * 77 + 1),
            stream: StreamId {
                component: Component::RandomizeObsNoise,
                env: l as u32,
                episode: 3 * l as u64,
            }
            .pack(),
            block: 1000 + l as u64,
        });
        let four = block4(at);
        assert_eq!(
            four,
            chacha8_lanes(at),
            "the SIMD path gives the portable one's words"
        );
        for (l, a) in at.iter().enumerate() {
            let id = StreamId {
                component: Component::RandomizeObsNoise,
                env: l as u32,
                episode: 3 * l as u64,
            };
            assert_eq!(four[l], block(l as u64 * 77 + 1, id, a.block), "lane {l}");
        }
    }

    #[test]
    fn the_fused_normals_are_irwin_hall_of_the_blocks_words() {
        for m in [0u64, 20250822, u64::MAX] {
            let at: [BlockAt; 4] = std::array::from_fn(|l| BlockAt {
                key: chacha_key(m),
                stream: l as u64 * 0x1_0000_0001 + m,
                block: 2 * l as u64 + (m >> 3),
            });
            let want = block4(at).map(|w| w.map(irwin_hall4));
            let got = irwin_hall4_block4(at);
            assert_eq!(
                got.map(|b| b.map(f32::to_bits)),
                want.map(|b| b.map(f32::to_bits))
            );
        }
    }

    #[test]
    fn irwin_hall4_is_centred_with_unit_variance() {
        let mut s16 = stream(2, Component::Test, 0, 0);
        let w: [u32; 16] = std::array::from_fn(|_| s16.next_u32());
        let mut v = [0.0f32; 16];
        irwin_hall4_16(&w, &mut v);
        assert_eq!(v, w.map(irwin_hall4));
        assert_eq!(irwin_hall4(0x8080_7f7f), 0.0);
        let (lo, hi) = (irwin_hall4(0), irwin_hall4(u32::MAX));
        // ±510/256 in units of the byte-uniforms' standard deviation: just inside ±2√3.
        assert!(
            (lo + 3.4506).abs() < 1e-4 && (hi - 3.4506).abs() < 1e-4,
            "{lo} {hi}"
        );
        let mut s = stream(1, Component::Test, 0, 0);
        let n = 200_000;
        let x: Vec<f64> = (0..n).map(|_| irwin_hall4(s.next_u32()) as f64).collect();
        let m = x.iter().sum::<f64>() / n as f64;
        let v = x.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / n as f64;
        assert!(
            m.abs() < 0.01 && (v - 1.0).abs() < 0.01,
            "mean {m} variance {v}"
        );
    }
}
