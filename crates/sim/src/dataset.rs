//! Random-interaction datasets (paper A.1) and their `.npz` files.
//!
//! Actions follow the paper's process: `a_0 ~ U([-1,1]^dA)`, then
//! `a_{t+1} = clip(a_t + N(0, 0.3^2))`. Each episode draws from its own ChaCha
//! stream derived from the seed and the episode index, so collection runs in
//! parallel yet gives the same bytes whatever the thread count.
//!
//! File layout (numpy: `d = np.load("data.npz")`):
//! - `frames` uint8 `[T, H, W, 3]`: one rendered frame per time step;
//! - `actions` float32 `[T, dA]`: the action applied at that frame (the last
//!   frame of an episode has no successor; its row is zero);
//! - `states` float32 `[T, dS]`: the true state at that frame;
//! - `episode` int64 `[T]` and `episode_starts` int64 `[E + 1]`: boundaries;
//! - `context_id` int64 `[T]`: which context the frame belongs to (0 without);
//! - `contexts` float32 `[C, dC]`: true context parameters;
//! - `context_images` uint8 `[C, H, W, 3]`: the scene of each context without
//!   the agent (input of the context autoencoder);
//! - `metadata`: a JSON string (env, layout, sizes, seed, elast version).

use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::limits::{check_fits, checked_bytes};
use crate::npz::{NpyArray, NpyData, read_npz_arrays, write_npz};
use crate::world::World;
use crate::{Env, SimError};

/// Standard deviation of the Gaussian action increments (paper A.1).
pub const ACTION_NOISE_STD: f32 = 0.3;
pub const FORMAT_VERSION: u32 = 1;

/// How much data to collect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CollectSize {
    /// Number of contexts (1 for envs without context).
    pub contexts: usize,
    /// Episodes per context.
    pub episodes_per_context: usize,
    /// Frames per episode.
    pub episode_len: usize,
}

impl CollectSize {
    /// The paper's sizes: 1000 x 25, or 100 contexts x 25 x 20.
    pub fn paper(context_env: bool) -> Self {
        if context_env {
            CollectSize {
                contexts: 100,
                episodes_per_context: 25,
                episode_len: 20,
            }
        } else {
            CollectSize {
                contexts: 1,
                episodes_per_context: 1000,
                episode_len: 25,
            }
        }
    }
    /// A small preset for tests and demos.
    pub fn quick(context_env: bool) -> Self {
        if context_env {
            CollectSize {
                contexts: 10,
                episodes_per_context: 10,
                episode_len: 20,
            }
        } else {
            CollectSize {
                contexts: 1,
                episodes_per_context: 100,
                episode_len: 25,
            }
        }
    }
    /// Saturating: an absurd size stays absurd instead of wrapping to a
    /// small one ([`collect`] refuses it).
    pub fn episodes(&self) -> usize {
        self.contexts.saturating_mul(self.episodes_per_context)
    }
    pub fn frames(&self) -> usize {
        self.episodes().saturating_mul(self.episode_len)
    }
}

/// What a dataset says about itself (stored as JSON in `metadata`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetMeta {
    pub format_version: u32,
    pub env: String,
    /// The block layout in force (TOML text), if a block env.
    pub layout: Option<String>,
    pub image_size: usize,
    pub frames_per_observation: usize,
    pub action_dim: usize,
    pub state_dim: usize,
    pub context_dim: usize,
    pub seed: u64,
    pub size: CollectSize,
    pub elast_version: String,
}

/// A loaded dataset; see the module docs for the meaning of each field.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub meta: DatasetMeta,
    pub frames: Vec<u8>,
    pub actions: Vec<f32>,
    pub states: Vec<f32>,
    pub episode: Vec<i64>,
    pub episode_starts: Vec<i64>,
    pub context_id: Vec<i64>,
    pub contexts: Vec<f32>,
    pub context_images: Vec<u8>,
}

/// What to collect from.
pub struct CollectSpec<'a> {
    /// A built-in env or a custom block world.
    pub world: &'a World,
    pub resolution: usize,
    pub size: CollectSize,
    pub seed: u64,
}

/// The paper's random action process, one episode's worth.
pub fn random_actions(rng: &mut ChaCha8Rng, dim: usize, len: usize) -> Vec<Vec<f32>> {
    let noise = Normal::new(0.0f32, ACTION_NOISE_STD)
        .unwrap_or_else(|_| unreachable!("constant std is valid"));
    let mut a: Vec<f32> = (0..dim).map(|_| rng.random_range(-1.0f32..=1.0)).collect();
    let mut out = Vec::with_capacity(len);
    for _ in 0..len {
        out.push(a.clone());
        for x in a.iter_mut() {
            *x = (*x + noise.sample(rng)).clamp(-1.0, 1.0);
        }
    }
    out
}

/// The random actions of episode `episode` of a dataset with seed `seed`,
/// the paper's process ([`random_actions`]) from the stream [`collect`]
/// uses, for collectors outside elast (the Python `elast.collect`). The
/// stream is the same; a simulated env's reset draws from it first, so
/// the sequence is not the one `collect` applies to that episode.
pub fn episode_actions(seed: u64, episode: usize, dim: usize, len: usize) -> Vec<Vec<f32>> {
    random_actions(
        &mut derived_rng(seed, STREAM_EPISODE, episode as u64),
        dim,
        len,
    )
}

/// Frames and actions recorded outside elast (the Python `elast.collect`
/// on any Gymnasium env), episode after episode.
pub struct ExternalRecording<'a> {
    /// The env's id; the dataset's env is `gym:<id>` ([`World::external`]).
    pub id: &'a str,
    /// Square RGB frames `[T, image_size, image_size, 3]`, row-major.
    pub frames: &'a [u8],
    pub image_size: usize,
    /// `[T, action_dim]`, in `[-1, 1]`: the action taken at each frame
    /// (the last frame of an episode has none; any value is ignored).
    pub actions: &'a [f32],
    pub action_dim: usize,
    /// `[T, state_dim]`: whatever true state the env reveals (may be empty).
    pub states: &'a [f32],
    pub state_dim: usize,
    /// Frames per episode, in order; their sum is `T`.
    pub episode_lengths: &'a [usize],
    pub seed: u64,
}

impl Dataset {
    /// A dataset of an external env, checked: sizes agree, actions are
    /// finite and in `[-1, 1]`, every episode has at least 2 frames.
    pub fn from_external(r: &ExternalRecording) -> Result<Dataset, SimError> {
        let world = World::external(r.id)?;
        let bad = |m: String| Err(SimError::Invalid(m));
        let t = r
            .episode_lengths
            .iter()
            .try_fold(0usize, |a, &l| a.checked_add(l))
            .ok_or_else(|| SimError::Invalid("episode lengths: their sum overflows".into()))?;
        let px = r
            .image_size
            .checked_mul(r.image_size)
            .and_then(|p| p.checked_mul(3))
            .ok_or_else(|| SimError::Invalid(format!("image size {} is absurd", r.image_size)))?;
        if r.image_size == 0 || Some(r.frames.len()) != t.checked_mul(px) {
            return bad(format!(
                "frames: {} bytes, expected {t} frames of {0}x{0}x3 = {} (the episode lengths sum to {t})",
                r.frames.len(),
                t.saturating_mul(px)
            ));
        }
        if r.action_dim == 0 || Some(r.actions.len()) != t.checked_mul(r.action_dim) {
            return bad(format!(
                "actions: {} values, expected {t} x {} (action_dim > 0)",
                r.actions.len(),
                r.action_dim
            ));
        }
        if Some(r.states.len()) != t.checked_mul(r.state_dim) {
            return bad(format!(
                "states: {} values, expected {t} x {}",
                r.states.len(),
                r.state_dim
            ));
        }
        if let Some(k) = r.episode_lengths.iter().position(|&l| l < 2) {
            return bad(format!(
                "episode {k} has {} frames; an episode needs at least 2",
                r.episode_lengths[k]
            ));
        }
        if let Some(i) = r
            .actions
            .iter()
            .position(|a| !a.is_finite() || a.abs() > 1.0)
        {
            return bad(format!(
                "action value {i} = {}: actions must be finite and in [-1, 1]",
                r.actions[i]
            ));
        }
        let episodes = r.episode_lengths.len();
        let len = r.episode_lengths.iter().copied().max().unwrap_or(0);
        let (mut episode, mut episode_starts) = (Vec::with_capacity(t), vec![0i64]);
        for (e, &l) in r.episode_lengths.iter().enumerate() {
            episode.extend(std::iter::repeat_n(e as i64, l));
            episode_starts.push(episode.len() as i64);
        }
        Ok(Dataset {
            meta: DatasetMeta {
                format_version: FORMAT_VERSION,
                env: world.name().to_string(),
                layout: None,
                image_size: r.image_size,
                frames_per_observation: 1,
                action_dim: r.action_dim,
                state_dim: r.state_dim,
                context_dim: 0,
                seed: r.seed,
                size: CollectSize {
                    contexts: 1,
                    episodes_per_context: episodes,
                    episode_len: len,
                },
                elast_version: crate::VERSION.to_string(),
            },
            frames: r.frames.to_vec(),
            actions: r.actions.to_vec(),
            states: r.states.to_vec(),
            episode,
            episode_starts,
            context_id: vec![0; t],
            contexts: Vec::new(),
            // No scene: the first frame stands for it (a context env's
            // scene image; unused without context).
            context_images: r.frames[..px.min(r.frames.len())].to_vec(),
        })
    }
}

/// A generator for one purpose (`stream`) and index, independent of any other.
pub fn derived_rng(seed: u64, stream: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    rng.set_stream(index);
    rng
}

const STREAM_CONTEXT: u64 = 1;
const STREAM_EPISODE: u64 = 2;

struct Episode {
    frames: Vec<u8>,
    actions: Vec<f32>,
    states: Vec<f32>,
}

fn collect_episode(
    env: &mut dyn Env,
    context: &[f32],
    seed: u64,
    index: usize,
    len: usize,
) -> Result<Episode, SimError> {
    let mut rng = derived_rng(seed, STREAM_EPISODE, index as u64);
    env.set_context(context)?;
    env.reset(&mut rng);
    let res = env.resolution();
    let frame_bytes = res * res * 3;
    let (da, ds) = (env.action_dim(), env.state_dim());
    let mut ep = Episode {
        frames: vec![0; len * frame_bytes],
        actions: vec![0.0; len * da],
        states: Vec::with_capacity(len * ds),
    };
    let actions = random_actions(&mut rng, da, len);
    for (t, a) in actions.iter().enumerate() {
        env.render(&mut ep.frames[t * frame_bytes..(t + 1) * frame_bytes])?;
        ep.states.extend(env.state());
        if t + 1 < len {
            ep.actions[t * da..(t + 1) * da].copy_from_slice(a);
            env.step(a)?;
        }
    }
    Ok(ep)
}

/// Collect a dataset. `progress` is called with the number of finished episodes.
pub fn collect(spec: &CollectSpec, progress: &(dyn Fn(usize) + Sync)) -> Result<Dataset, SimError> {
    let mut probe = spec.world.make(spec.resolution)?;
    let size = spec.size;
    if size.episodes() == 0 || size.episode_len < 2 {
        return Err(SimError::Invalid(format!(
            "dataset needs at least one episode of at least 2 frames, got {} episodes of {}",
            size.episodes(),
            size.episode_len
        )));
    }
    let context_dim = probe.context_dim();
    let contexts_n = if context_dim > 0 { size.contexts } else { 1 };
    let res = probe.resolution();
    let frame_bytes = res * res * 3;
    // Episodes are gathered, then copied into one buffer: each frame twice,
    // with its action and state.
    let per_frame = 2 * (frame_bytes + 4 * (probe.action_dim() + probe.state_dim()) + 16);
    let frames_n = contexts_n
        .checked_mul(size.episodes_per_context)
        .and_then(|e| e.checked_mul(size.episode_len));
    check_fits(
        &format!(
            "a dataset of {contexts_n} contexts x {} episodes x {} frames at {res}x{res}",
            size.episodes_per_context, size.episode_len
        ),
        frames_n.and_then(|f| checked_bytes(&[f, per_frame])),
    )?;
    let mut contexts = Vec::with_capacity(contexts_n * context_dim);
    let mut context_images = vec![0u8; contexts_n * frame_bytes];
    for c in 0..contexts_n {
        if context_dim > 0 {
            probe.sample_context(&mut derived_rng(spec.seed, STREAM_CONTEXT, c as u64));
        }
        contexts.extend(probe.context());
        probe.render_scene(&mut context_images[c * frame_bytes..(c + 1) * frame_bytes])?;
    }
    let episodes_n = contexts_n * size.episodes_per_context;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let episodes: Vec<Episode> = (0..episodes_n)
        .into_par_iter()
        .map_init(
            || spec.world.make(spec.resolution),
            |env, i| {
                let env = env.as_mut().map_err(|e| SimError::Invalid(e.to_string()))?;
                let c = i / size.episodes_per_context;
                let ctx = &contexts[c * context_dim..(c + 1) * context_dim];
                let ep = collect_episode(env.as_mut(), ctx, spec.seed, i, size.episode_len);
                progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                ep
            },
        )
        .collect::<Result<_, _>>()?;
    let len = size.episode_len;
    let mut data = Dataset {
        meta: DatasetMeta {
            format_version: FORMAT_VERSION,
            env: probe.name().to_string(),
            layout: spec.world.layout_text()?,
            image_size: res,
            frames_per_observation: 1,
            action_dim: probe.action_dim(),
            state_dim: probe.state_dim(),
            context_dim,
            seed: spec.seed,
            size: CollectSize {
                contexts: contexts_n,
                ..size
            },
            elast_version: crate::VERSION.to_string(),
        },
        frames: Vec::with_capacity(episodes_n * len * frame_bytes),
        actions: Vec::new(),
        states: Vec::new(),
        episode: Vec::new(),
        episode_starts: Vec::with_capacity(episodes_n + 1),
        context_id: Vec::new(),
        contexts,
        context_images,
    };
    for (i, ep) in episodes.into_iter().enumerate() {
        data.episode_starts.push((i * len) as i64);
        data.frames.extend(ep.frames);
        data.actions.extend(ep.actions);
        data.states.extend(ep.states);
        data.episode.extend(std::iter::repeat_n(i as i64, len));
        data.context_id.extend(std::iter::repeat_n(
            (i / size.episodes_per_context) as i64,
            len,
        ));
    }
    data.episode_starts.push((episodes_n * len) as i64);
    Ok(data)
}

impl Dataset {
    pub fn len(&self) -> usize {
        self.episode.len()
    }
    pub fn is_empty(&self) -> bool {
        self.episode.is_empty()
    }
    pub fn frame(&self, t: usize) -> &[u8] {
        let n = self.meta.image_size * self.meta.image_size * 3;
        &self.frames[t * n..(t + 1) * n]
    }
    pub fn state(&self, t: usize) -> &[f32] {
        let d = self.meta.state_dim;
        &self.states[t * d..(t + 1) * d]
    }
    pub fn action(&self, t: usize) -> &[f32] {
        let d = self.meta.action_dim;
        &self.actions[t * d..(t + 1) * d]
    }
    /// Indices `t` whose successor `t + 1` is in the same episode.
    pub fn transitions(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len().saturating_sub(1)).filter(|&t| self.episode[t] == self.episode[t + 1])
    }

    pub fn save(&self, path: &Path) -> Result<(), SimError> {
        let m = &self.meta;
        let (t, r) = (self.len(), m.image_size);
        let c = self
            .contexts
            .len()
            .checked_div(m.context_dim)
            .unwrap_or(self.context_images.len() / (r * r * 3));
        let meta = serde_json::to_string(m).map_err(|e| SimError::Invalid(e.to_string()))?;
        let arrays = [
            (
                "frames",
                NpyArray::u8(vec![t, r, r, 3], self.frames.clone()),
            ),
            (
                "actions",
                NpyArray::f32(vec![t, m.action_dim], self.actions.clone()),
            ),
            (
                "states",
                NpyArray::f32(vec![t, m.state_dim], self.states.clone()),
            ),
            ("episode", NpyArray::i64(vec![t], self.episode.clone())),
            (
                "episode_starts",
                NpyArray::i64(vec![self.episode_starts.len()], self.episode_starts.clone()),
            ),
            (
                "context_id",
                NpyArray::i64(vec![t], self.context_id.clone()),
            ),
            (
                "contexts",
                NpyArray::f32(vec![c, m.context_dim], self.contexts.clone()),
            ),
            (
                "context_images",
                NpyArray::u8(
                    vec![self.context_images.len() / (r * r * 3), r, r, 3],
                    self.context_images.clone(),
                ),
            ),
            ("metadata", NpyArray::string(&meta)),
        ];
        let refs: Vec<(&str, &NpyArray)> = arrays.iter().map(|(n, a)| (*n, a)).collect();
        write_npz(path, &refs)
    }

    /// The arrays of a dataset file; others in it are ignored.
    const ARRAYS: [&'static str; 9] = [
        "metadata",
        "frames",
        "actions",
        "states",
        "episode",
        "context_id",
        "episode_starts",
        "contexts",
        "context_images",
    ];

    /// Load and check a dataset: every array present, shapes consistent with
    /// each other and with the metadata.
    pub fn load(path: &Path) -> Result<Dataset, SimError> {
        let mut arrays = read_npz_arrays(path, Some(&Self::ARRAYS))?;
        let bad = |m: String| SimError::file(path, m);
        let mut take = |name: &str| {
            arrays
                .remove(name)
                .ok_or_else(|| bad(format!("missing array '{name}'")))
        };
        let meta_arr = take("metadata")?;
        let NpyData::Str(meta_text) = meta_arr.data else {
            return Err(bad("'metadata' must be a JSON string".into()));
        };
        let meta: DatasetMeta = serde_json::from_str(&meta_text)
            .map_err(|e| bad(format!("metadata is not valid dataset metadata: {e}")))?;
        if meta.format_version != FORMAT_VERSION {
            return Err(bad(format!(
                "metadata.format_version = {}, this elast reads {FORMAT_VERSION}",
                meta.format_version
            )));
        }
        if !crate::ENV_NAMES.contains(&meta.env.as_str())
            && meta.layout.is_none()
            && !meta.env.starts_with(crate::world::EXTERNAL_PREFIX)
        {
            return Err(bad(format!(
                "metadata.env = '{}' is not a known environment",
                meta.env
            )));
        }
        let frames = take("frames")?;
        let t = *frames.shape.first().unwrap_or(&0);
        let r = meta.image_size;
        let expect = |a: &NpyArray,
                      name: &str,
                      shape: &[usize],
                      dtype: &str|
         -> Result<(), SimError> {
            if a.shape != shape || a.dtype_name() != dtype {
                return Err(bad(format!(
                    "array '{name}' is {} {:?}, expected {dtype} {shape:?} (from metadata and 'frames')",
                    a.dtype_name(),
                    a.shape
                )));
            }
            Ok(())
        };
        expect(&frames, "frames", &[t, r, r, 3], "uint8")?;
        let actions = take("actions")?;
        expect(&actions, "actions", &[t, meta.action_dim], "float32")?;
        let states = take("states")?;
        expect(&states, "states", &[t, meta.state_dim], "float32")?;
        let episode = take("episode")?;
        expect(&episode, "episode", &[t], "int64")?;
        let context_id = take("context_id")?;
        expect(&context_id, "context_id", &[t], "int64")?;
        let starts = take("episode_starts")?;
        let contexts = take("contexts")?;
        let c = *contexts.shape.first().unwrap_or(&0);
        expect(&contexts, "contexts", &[c, meta.context_dim], "float32")?;
        let images = take("context_images")?;
        expect(
            &images,
            "context_images",
            &[images.shape.first().copied().unwrap_or(0), r, r, 3],
            "uint8",
        )?;
        let (
            NpyData::U8(frames),
            NpyData::F32(actions),
            NpyData::F32(states),
            NpyData::I64(episode),
            NpyData::I64(episode_starts),
            NpyData::I64(context_id),
            NpyData::F32(contexts),
            NpyData::U8(context_images),
        ) = (
            frames.data,
            actions.data,
            states.data,
            episode.data,
            starts.data,
            context_id.data,
            contexts.data,
            images.data,
        )
        else {
            return Err(bad("array 'episode_starts' must be int64".into()));
        };
        let ok_starts = episode_starts.first() == Some(&0)
            && episode_starts.last() == Some(&(t as i64))
            && episode_starts.windows(2).all(|w| w[0] < w[1]);
        if !ok_starts {
            return Err(bad(
                "array 'episode_starts' must rise strictly from 0 to the number of frames".into(),
            ));
        }
        let n_ctx = context_images.len() / (r * r * 3).max(1);
        if let Some(bad_id) = context_id
            .iter()
            .find(|&&k| k < 0 || k as usize >= n_ctx.max(1))
        {
            return Err(bad(format!(
                "context_id {bad_id} is out of range 0..{n_ctx}"
            )));
        }
        Ok(Dataset {
            meta,
            frames,
            actions,
            states,
            episode,
            episode_starts,
            context_id,
            contexts,
            context_images,
        })
    }
}

/// Pick `n` frame indices spread over the dataset (for montages).
pub fn sample_frame_indices(len: usize, n: usize, seed: u64) -> Vec<usize> {
    let mut rng = derived_rng(seed, 99, 0);
    let mut idx: Vec<usize> = (0..n.min(len)).map(|_| rng.random_range(0..len)).collect();
    idx.sort_unstable();
    idx
}

/// Default file name for a dataset.
pub fn default_path(env: &str, seed: u64) -> PathBuf {
    PathBuf::from(format!("data/{env}-seed{seed}.npz"))
}
