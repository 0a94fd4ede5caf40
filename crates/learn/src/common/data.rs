//! A dataset seen as training material: the train/validation split by
//! trajectory, transition indices, and batch tensors.

use elast_sim::Env;
use elast_sim::dataset::{Dataset, DatasetMeta};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::common::nets::images_to_tensor;
use crate::error::{LearnError, Result};

/// The split of a dataset into training and validation trajectories.
#[derive(Clone, Debug)]
pub struct Split {
    /// Episodes used for training.
    pub train_episodes: Vec<usize>,
    /// Episodes held out.
    pub val_episodes: Vec<usize>,
    /// Transition indices `t` (frame `t` to `t + 1`) of the training episodes.
    pub train: Vec<usize>,
    /// Transition indices of the validation episodes.
    pub val: Vec<usize>,
}

/// How much data a training saw, as ELAST's and Visual-BC's reports record
/// it (flattened into their JSON: the field names stay top-level).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitCounts {
    /// Frames in the dataset.
    pub frames: usize,
    /// Training trajectories.
    pub episodes_train: usize,
    /// Validation trajectories.
    pub episodes_val: usize,
    /// Training transitions.
    pub transitions_train: usize,
    /// Validation transitions.
    pub transitions_val: usize,
}

impl SplitCounts {
    /// The counts of `split` of `ds`.
    pub fn of(ds: &Dataset, split: &Split) -> Self {
        SplitCounts {
            frames: ds.len(),
            episodes_train: split.train_episodes.len(),
            episodes_val: split.val_episodes.len(),
            transitions_train: split.train.len(),
            transitions_val: split.val.len(),
        }
    }
}

/// Checks that `ds` is something this crate can train on.
pub fn check_dataset(ds: &Dataset) -> Result<()> {
    let m = &ds.meta;
    let bad = |s: String| Err(LearnError::Data(s));
    if m.frames_per_observation != 1 {
        return bad(format!(
            "observations of {} stacked frames are not supported (1 frame per observation)",
            m.frames_per_observation
        ));
    }
    if m.image_size < 16 || !m.image_size.is_multiple_of(16) {
        return bad(format!(
            "image size {} is not a multiple of 16 (the encoder's geometry halves it four times)",
            m.image_size
        ));
    }
    let t = ds.len();
    let px = m.image_size * m.image_size * 3;
    if ds.frames.len() != t * px
        || ds.actions.len() != t * m.action_dim
        || ds.context_id.len() != t
        || ds.episode_starts.len() < 2
    {
        return bad("array lengths disagree with each other".into());
    }
    if m.action_dim == 0 {
        return bad("actions have zero width".into());
    }
    if let Some(i) = ds.actions.iter().position(|a| !a.is_finite()) {
        return bad(format!("action value {i} is not finite"));
    }
    let episodes = ds.episode_starts.len() - 1;
    if episodes < 2 {
        return bad(format!(
            "{episodes} trajectory: need at least 2 (one to train on, one to validate with)"
        ));
    }
    if m.context_dim > 0 {
        let n_ctx = ds.context_images.len() / px;
        if n_ctx == 0 {
            return bad("a context env's dataset without context images".into());
        }
        if ds.context_id.iter().any(|&c| c < 0 || c as usize >= n_ctx) {
            return bad("context_id out of range of context_images".into());
        }
    }
    Ok(())
}

/// Frame range `[start, end)` of episode `e`.
pub fn episode_range(ds: &Dataset, e: usize) -> (usize, usize) {
    (
        ds.episode_starts[e] as usize,
        ds.episode_starts[e + 1] as usize,
    )
}

/// Splits by trajectory: `val_fraction` of the episodes (at least one) are
/// held out, chosen by `rng`.
pub fn split(ds: &Dataset, val_fraction: f64, rng: &mut ChaCha8Rng) -> Result<Split> {
    let episodes = ds.episode_starts.len() - 1;
    let mut order: Vec<usize> = (0..episodes).collect();
    order.shuffle(rng);
    let n_val = ((episodes as f64 * val_fraction).round() as usize).clamp(1, episodes - 1);
    let mut val_episodes = order[..n_val].to_vec();
    let mut train_episodes = order[n_val..].to_vec();
    val_episodes.sort_unstable();
    train_episodes.sort_unstable();
    let transitions = |eps: &[usize]| {
        eps.iter()
            .flat_map(|&e| {
                let (s, end) = episode_range(ds, e);
                s..end.saturating_sub(1)
            })
            .collect::<Vec<_>>()
    };
    let train = transitions(&train_episodes);
    let val = transitions(&val_episodes);
    if train.is_empty() || val.is_empty() {
        return Err(LearnError::Data(
            "no transitions in the training or validation split (episodes of 1 frame?)".into(),
        ));
    }
    Ok(Split {
        train_episodes,
        val_episodes,
        train,
        val,
    })
}

/// Frames `idx` as `[n, 3, H, W]` in `[-1, 1]` (channels-last strides unless
/// `contiguous`).
pub fn frames(ds: &Dataset, idx: &[usize], contiguous: bool) -> Result<Tensor> {
    let px = ds.meta.image_size * ds.meta.image_size * 3;
    let mut buf = Vec::with_capacity(idx.len() * px);
    for &t in idx {
        buf.extend_from_slice(&ds.frames[t * px..(t + 1) * px]);
    }
    images_to_tensor(&buf, ds.meta.image_size, contiguous)
}

/// Index tensor (`int64`) for `index_select`.
pub fn index_tensor(idx: &[usize]) -> Tensor {
    let v: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
    Tensor::from_slice(&v)
}

/// All actions as `[T, dA]`.
pub fn actions(ds: &Dataset) -> Tensor {
    Tensor::from_slice(&ds.actions).view([ds.len() as i64, ds.meta.action_dim as i64])
}

/// `[T]` context index of each frame.
pub fn context_ids(ds: &Dataset) -> Tensor {
    Tensor::from_slice(&ds.context_id).to_kind(Kind::Int64)
}

/// The last frame index of the episode that frame `t` belongs to.
pub fn episode_last(ds: &Dataset) -> Vec<usize> {
    let mut last = vec![0; ds.len()];
    for e in 0..ds.episode_starts.len() - 1 {
        let (s, end) = episode_range(ds, e);
        for l in &mut last[s..end] {
            *l = end - 1;
        }
    }
    last
}

/// The environment a dataset or checkpoint describes (its recorded layout
/// for block envs).
pub fn env_for(meta: &DatasetMeta) -> Result<Box<dyn Env>> {
    env_named(&meta.env, meta.layout.as_deref(), meta.image_size)
}

fn env_named(env: &str, layout: Option<&str>, size: usize) -> Result<Box<dyn Env>> {
    match layout {
        Some(text) => {
            let layout = elast_sim::layout::BlockLayout::parse(text, env)?;
            Ok(Box::new(elast_sim::block::BlockEnv::new(layout, size)?))
        }
        None => Ok(elast_sim::make_env(env, None, size)?),
    }
}

/// Checks `ds` for training and sets libtorch's intra-op threads (`None`:
/// its default).
pub(crate) fn prepare(ds: &Dataset, threads: Option<usize>) -> Result<()> {
    check_dataset(ds)?;
    crate::common::memory::check_training_fits(ds.frames.len())?;
    if let Some(n) = threads {
        tch::set_num_threads(n as i32);
    }
    Ok(())
}

/// The split of ELAST, CPC-BC and Visual-BC: one seed holds out the same
/// trajectories for all three.
pub(crate) fn elast_split(ds: &Dataset, val_fraction: f64, seed: u64) -> Result<Split> {
    split(
        ds,
        val_fraction,
        &mut crate::common::seed::stream(seed, crate::common::seed::ElastStream::Split),
    )
}

/// The latent width of an external env's model unless configured (no env
/// to ask): the paper's widest (Table 4).
pub const EXTERNAL_LATENT_DIM: usize = 16;

/// The latent width: `configured`, else the env's.
pub(crate) fn latent_width(configured: Option<usize>, meta: &DatasetMeta) -> Result<usize> {
    match configured {
        Some(d) => Ok(d),
        None if meta.env.starts_with(elast_sim::world::EXTERNAL_PREFIX) => Ok(EXTERNAL_LATENT_DIM),
        None => Ok(env_for(meta)?.latent_dim()),
    }
}

/// Per-frame context codes `[T, dc]` from per-context `codes` `[C, dc]`.
pub(crate) fn frame_codes(codes: &Tensor, ds: &Dataset) -> Tensor {
    codes.index_select(0, &context_ids(ds))
}

/// Up to 256 frames of `train` in a random order, for the data-dependent
/// initialisation of an encoder.
pub(crate) fn probe(train: &[usize], rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut probe = train.to_vec();
    probe.shuffle(rng);
    probe.truncate(256);
    probe
}
