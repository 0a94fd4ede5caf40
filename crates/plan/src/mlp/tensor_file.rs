//! Networks in safetensors files (layout in the module docs of [`super`]).

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::{Activation, LayerWeights, Mlp, MlpError};

pub(super) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Serialises networks (each under its prefix) and `metadata` to safetensors bytes.
pub fn mlps_to_bytes(
    mlps: &[(&str, &Mlp)],
    metadata: &HashMap<String, String>,
) -> Result<Vec<u8>, MlpError> {
    let tensors: Vec<(String, Vec<usize>, Vec<u8>)> =
        mlps.iter().flat_map(|(p, m)| m.tensors(p)).collect();
    let views = tensors
        .iter()
        .map(|(name, shape, data)| {
            TensorView::new(Dtype::F32, shape.clone(), data).map(|v| (name.clone(), v))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut meta = metadata.clone();
    for (p, m) in mlps {
        let acts: Vec<String> = m.activations().iter().map(|a| a.to_string()).collect();
        meta.insert(format!("{p}.activations"), acts.join(","));
    }
    Ok(safetensors::serialize(views, Some(meta))?)
}

/// Writes networks (each under its prefix) and `metadata` to a safetensors
/// file, atomically (a temporary file in the same folder, then a rename).
pub fn save_mlps(
    path: impl AsRef<Path>,
    mlps: &[(&str, &Mlp)],
    metadata: &HashMap<String, String>,
) -> Result<(), MlpError> {
    let path = path.as_ref();
    let bytes = mlps_to_bytes(mlps, metadata)?;
    let io = |source| MlpError::Io {
        path: path.display().to_string(),
        source,
    };
    write_durably(path, &bytes).map_err(io)
}

/// Temp file (unique per process and write), fsync, rename, fsync the
/// folder: a crash leaves the old file or the new one, never a torn one.
/// (`elast_sim::io::write_atomic` does the same for the rest of the
/// workspace; the planner depends on no workspace crate.)
fn write_durably(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.{n}.tmp", std::process::id()));
    let tmp = std::path::PathBuf::from(tmp);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    // Best effort: some file systems (and non-Unix systems) cannot sync a
    // folder, and the rename is then all there is.
    if cfg!(unix) {
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
        let _ = std::fs::File::open(dir.unwrap_or(Path::new("."))).and_then(|d| d.sync_all());
    }
    Ok(())
}

/// A safetensors file held in memory, from which networks are read by prefix.
#[derive(Clone, Debug)]
pub struct TensorFile {
    bytes: Vec<u8>,
    metadata: HashMap<String, String>,
}

impl TensorFile {
    /// Reads and checks a file.
    pub fn open(path: impl AsRef<Path>) -> Result<TensorFile, MlpError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| MlpError::Io {
            path: path.display().to_string(),
            source,
        })?;
        TensorFile::from_bytes(bytes)
    }

    /// Checks bytes already in memory.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<TensorFile, MlpError> {
        let (_, meta) = SafeTensors::read_metadata(&bytes)?;
        let metadata = meta.metadata().clone().unwrap_or_default();
        Ok(TensorFile { bytes, metadata })
    }

    /// The file's string metadata.
    pub fn metadata(&self) -> &HashMap<String, String> {
        &self.metadata
    }

    /// Names of all tensors in the file.
    pub fn names(&self) -> Result<Vec<String>, MlpError> {
        let st = SafeTensors::deserialize(&self.bytes)?;
        let mut names: Vec<String> = st.names().into_iter().map(str::to_string).collect();
        names.sort();
        Ok(names)
    }

    /// Reads the network stored under `prefix`.
    pub fn mlp(&self, prefix: &str) -> Result<Mlp, MlpError> {
        let st = SafeTensors::deserialize(&self.bytes)?;
        let head = format!("{prefix}.");
        let mut indices: Vec<usize> = st
            .names()
            .into_iter()
            .filter_map(|n| n.strip_prefix(&head)?.strip_suffix(".weight")?.parse().ok())
            .collect();
        indices.sort_unstable();
        indices.dedup();
        if indices.is_empty() {
            return Err(MlpError::MissingTensor(format!("{prefix}.0.weight")));
        }
        let key = format!("{prefix}.activations");
        let acts: Option<Vec<Activation>> = self
            .metadata
            .get(&key)
            .map(|s| s.split(',').map(str::parse).collect::<Result<_, _>>())
            .transpose()?;
        if let Some(a) = &acts
            && a.len() != indices.len()
        {
            return Err(MlpError::ActivationCount {
                key,
                expected: indices.len(),
                got: a.len(),
            });
        }
        let n = indices.len();
        let mut layers = Vec::with_capacity(n);
        for (k, &i) in indices.iter().enumerate() {
            let wname = format!("{prefix}.{i}.weight");
            let bname = format!("{prefix}.{i}.bias");
            let (wshape, weight) = read_f32(&st, &wname)?;
            let (bshape, bias) = read_f32(&st, &bname)?;
            let &[out_dim, in_dim] = wshape.as_slice() else {
                return Err(MlpError::BadShape {
                    name: wname,
                    got: wshape,
                    expected: "[out, in]".into(),
                });
            };
            if bshape != [out_dim] {
                return Err(MlpError::BadShape {
                    name: bname,
                    got: bshape,
                    expected: format!("[{out_dim}]"),
                });
            }
            if let Some(prev) = layers.last().map(|l: &LayerWeights| l.out_dim)
                && prev != in_dim
            {
                return Err(MlpError::BadShape {
                    name: wname,
                    got: vec![out_dim, in_dim],
                    expected: format!("[_, {prev}] to take the previous layer's output"),
                });
            }
            let activation = match &acts {
                Some(a) => a[k],
                None if k + 1 == n => Activation::Identity,
                None => Activation::LEAKY_RELU,
            };
            layers.push(LayerWeights {
                weight,
                bias,
                in_dim,
                out_dim,
                activation,
            });
        }
        Mlp::new(layers)
    }
}

fn read_f32(st: &SafeTensors<'_>, name: &str) -> Result<(Vec<usize>, Vec<f32>), MlpError> {
    let t = st
        .tensor(name)
        .map_err(|_| MlpError::MissingTensor(name.to_string()))?;
    let data: Cow<'_, [u8]> = Cow::Borrowed(t.data());
    let values = match t.dtype() {
        Dtype::F32 => data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
        Dtype::F64 => data
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                f64::from_le_bytes(b) as f32
            })
            .collect(),
        other => {
            return Err(MlpError::BadDtype {
                name: name.to_string(),
                dtype: format!("{other:?}"),
            });
        }
    };
    Ok((t.shape().to_vec(), values))
}
