//! HTM's view of a dataset: images as tensors, the context image of every
//! frame, episode frames and partners.

use elast_sim::dataset::Dataset;
use tch::Tensor;

use crate::common::data;
use crate::error::Result;
use crate::htm::nets::unit_images;

/// Images `idx` of a `[T, H, W, 3]` byte array as `[n, 3, H, W]` in `[0, 1]`.
pub(super) fn gather(frames: &[u8], size: usize, idx: &[usize]) -> Result<Tensor> {
    let px = size * size * 3;
    let mut buf = Vec::with_capacity(idx.len() * px);
    for &t in idx {
        buf.extend_from_slice(&frames[t * px..(t + 1) * px]);
    }
    unit_images(&buf, size)
}

/// The context side of the dataset: one image per context and the context
/// of every frame.
pub(super) struct Contexts {
    /// `[C, 3, H, W]` in `[0, 1]`; `None` without context.
    pub images: Option<Tensor>,
    /// Context index of every frame (0 without context).
    pub of_frame: Vec<usize>,
    pub count: usize,
}

impl Contexts {
    pub(super) fn new(ds: &Dataset) -> Result<Self> {
        let s = ds.meta.image_size;
        let px = s * s * 3;
        if ds.meta.context_dim == 0 {
            return Ok(Contexts {
                images: None,
                of_frame: vec![0; ds.len()],
                count: 1,
            });
        }
        let count = ds.context_images.len() / px;
        Ok(Contexts {
            images: Some(unit_images(&ds.context_images, s)?.contiguous()),
            of_frame: ds.context_id.iter().map(|&c| c as usize).collect(),
            count,
        })
    }

    /// Context images of frames (or of contexts, `by_context`).
    pub(super) fn select(&self, idx: &[usize], by_context: bool) -> Option<Tensor> {
        self.images.as_ref().map(|im| {
            let ids: Vec<usize> = if by_context {
                idx.to_vec()
            } else {
                idx.iter().map(|&t| self.of_frame[t]).collect()
            };
            im.index_select(0, &data::index_tensor(&ids))
        })
    }
}

/// Every frame of the given episodes.
pub(super) fn episode_frames(ds: &Dataset, episodes: &[usize]) -> Vec<usize> {
    episodes
        .iter()
        .flat_map(|&e| {
            let (s, end) = data::episode_range(ds, e);
            s..end
        })
        .collect()
}

/// For each frame `t` of `frames`, another frame of its episode 5 steps
/// away (later if the episode has it, else earlier; itself in episodes
/// shorter than 6 frames).
pub(super) fn episode_partners(ds: &Dataset, frames: &[usize]) -> Vec<usize> {
    let last = data::episode_last(ds);
    frames
        .iter()
        .map(|&t| {
            if t + 5 <= last[t] {
                t + 5
            } else {
                t.saturating_sub(5)
                    .max(ds.episode_starts[ds.episode[t] as usize] as usize)
            }
        })
        .collect()
}
