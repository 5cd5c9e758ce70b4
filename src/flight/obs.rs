//! The observation's layout: its length and its blocks (what the noise sections address).

/// Observation length.
pub const OBS_DIM: usize = 20;

/// The observation blocks, in observation order: p_rel (3), the body-frame unit vector to the
/// waypoint (3), q (4), body velocity (3), body rates (3), the last action (4).
pub const OBS_BLOCKS: [(&str, usize); 6] = [
    ("p_rel", 3),
    ("p_rel_body_unit", 3),
    ("q", 4),
    ("v_body", 3),
    ("w_body", 3),
    ("a_prev", 4),
];

/// σ per observation value from σ per observation block ([`OBS_BLOCKS`]); None when all are 0.
pub fn per_obs_value(std: &[f64; 6]) -> Option<[f64; OBS_DIM]> {
    std.iter().any(|&x| x > 0.0).then(|| {
        let mut per = [0.0; OBS_DIM];
        let mut i = 0;
        for (b, (_, len)) in OBS_BLOCKS.iter().enumerate() {
            for _ in 0..*len {
                per[i] = std[b];
                i += 1;
            }
        }
        per
    })
}

/// The observation block ([`OBS_BLOCKS`] index) of each observation value.
pub const OBS_BLOCK_OF: [usize; OBS_DIM] = {
    let mut of = [0; OBS_DIM];
    let (mut b, mut i) = (0, 0);
    while b < OBS_BLOCKS.len() {
        let mut j = 0;
        while j < OBS_BLOCKS[b].1 {
            of[i] = b;
            i += 1;
            j += 1;
        }
        b += 1;
    }
    of
};
