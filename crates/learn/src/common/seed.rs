//! Named random streams: every random draw of training comes from a
//! ChaCha8 stream picked by (seed, stream), so that adding a draw to one
//! stage never shifts another stage's numbers. The stream numbers are part
//! of what a seed means (changing one changes trained weights), hence
//! fixed discriminants rather than declaration order.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A family of named streams: how its seeds are salted and where its
/// libtorch seeds start, so that two families never share a stream.
pub(crate) trait Streams: Copy {
    /// XORed into the seed before the ChaCha8 generator is made.
    const SALT: u64;
    /// Added to the stream id for libtorch's global seed.
    const TORCH_OFFSET: u64;
    /// The stream number.
    fn id(self) -> u64;
}

/// A [`Streams`] family: an enum of fixed stream numbers with its salt and
/// libtorch offset, so that every family is declared the same way.
macro_rules! stream_family {
    (
        $(#[$doc:meta])*
        $name:ident, salt = $salt:expr, torch_offset = $offset:expr;
        $( $(#[$vdoc:meta])* $variant:ident = $id:expr, )*
    ) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        #[repr(u64)]
        pub(crate) enum $name {
            $( $(#[$vdoc])* $variant = $id, )*
        }

        impl Streams for $name {
            const SALT: u64 = $salt;
            const TORCH_OFFSET: u64 = $offset;
            fn id(self) -> u64 {
                self as u64
            }
        }
    };
}

stream_family! {
    /// The streams of ELAST's training and of the two BC baselines.
    ElastStream, salt = 0, torch_offset = 0;
    /// The training / validation split of trajectories (shared by ELAST,
    /// CPC-BC and Visual-BC, so one seed holds out the same trajectories).
    Split = 0,
    /// Context autoencoder: initialisation, order of scene images.
    ContextAe = 1,
    /// Encoder and forward model: initialisation, batch order.
    Encoder = 2,
    /// Ensemble: initialisation, bootstrap, batch order.
    Ensemble = 3,
    /// Density: initialisation, batch order.
    Density = 4,
    /// Local policy: initialisation, batch order, subgoals.
    Policy = 5,
    /// Freshly drawn contexts rendered for the context autoencoder (with
    /// [`SCENE_SALT`] on the seed).
    ContextScenes = 7,
    /// CPC-BC goal policy: initialisation, batch order, hindsight goals.
    GoalPolicy = 8,
    /// Visual-BC: initialisation, batch order, hindsight goals.
    VisualBc = 9,
    /// Order of the encoder's validation transitions.
    EncoderVal = 20,
    /// Frames for the encoder's data-dependent initialisation.
    EncoderProbe = 21,
    /// Lags of the encoder's multi-step term (`encoder.lag_weight`).
    EncoderLag = 22,
    /// The local policy's fixed validation subgoals.
    PolicyVal = 50,
    /// Shuffled pairs of the density's validation AUC.
    Calibrate = 60,
    /// CPC-BC's fixed validation goals.
    GoalPolicyVal = 80,
    /// Visual-BC's fixed validation goals.
    VisualBcVal = 90,
    /// Frames for Visual-BC's data-dependent initialisation.
    VisualBcProbe = 109,
}

/// Salt of [`ElastStream::ContextScenes`]: the scenes must never repeat
/// the draws the dataset's own contexts came from.
pub(crate) const SCENE_SALT: u64 = 0x005e_ed5c_eee5;

stream_family! {
    /// The streams of HTM's training.
    HtmStream, salt = 0x4854_4d00, torch_offset = 700;
    /// Initialisation of the networks and the split.
    Init = 0,
    /// CVAE: validation frames, decoder bias, batch order.
    Cvae = 1,
    /// Energy model: pools, batches, negatives.
    Energy = 2,
    /// Actor: batch order.
    Actor = 3,
    /// The energy model's fixed validation batches and pool.
    EnergyVal = 20,
    /// Counting the energy model's steps per epoch.
    EnergySteps = 21,
}

/// The generator of stream `s` under `seed`.
pub(crate) fn stream<S: Streams>(seed: u64, s: S) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ S::SALT);
    rng.set_stream(s.id());
    rng
}

/// Seeds libtorch's global generator (initialisation, `randn`) for stream `s`.
pub(crate) fn torch_seed<S: Streams>(seed: u64, s: S) {
    let v = seed
        .wrapping_mul(1000)
        .wrapping_add(S::TORCH_OFFSET + s.id());
    tch::manual_seed((v & 0x7fff_ffff_ffff) as i64);
}
