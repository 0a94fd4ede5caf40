//! Minimal `.npy` / `.npz` reading and writing: what numpy's `np.load` reads
//! with no other package (little-endian, C order; `u1`, `<f4`, `<i8` and
//! scalar unicode strings).
//!
//! Writes are atomic: a temporary file beside the target, then a rename, so a
//! killed run never leaves a half-written dataset under the real name.

use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};
use std::path::Path;

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipArchive, ZipWriter};

use crate::SimError;

#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    U8(Vec<u8>),
    F32(Vec<f32>),
    I64(Vec<i64>),
    /// A 0-d numpy unicode string (`<U{n}`), e.g. JSON metadata.
    Str(String),
}

#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: NpyData,
}

impl NpyArray {
    pub fn u8(shape: Vec<usize>, data: Vec<u8>) -> Self {
        NpyArray {
            shape,
            data: NpyData::U8(data),
        }
    }
    pub fn f32(shape: Vec<usize>, data: Vec<f32>) -> Self {
        NpyArray {
            shape,
            data: NpyData::F32(data),
        }
    }
    pub fn i64(shape: Vec<usize>, data: Vec<i64>) -> Self {
        NpyArray {
            shape,
            data: NpyData::I64(data),
        }
    }
    pub fn string(s: &str) -> Self {
        NpyArray {
            shape: Vec::new(),
            data: NpyData::Str(s.to_string()),
        }
    }

    fn len(&self) -> usize {
        match &self.data {
            NpyData::U8(v) => v.len(),
            NpyData::F32(v) => v.len(),
            NpyData::I64(v) => v.len(),
            NpyData::Str(_) => 1,
        }
    }

    fn descr(&self) -> String {
        match &self.data {
            NpyData::U8(_) => "|u1".into(),
            NpyData::F32(_) => "<f4".into(),
            NpyData::I64(_) => "<i8".into(),
            NpyData::Str(s) => format!("<U{}", s.chars().count().max(1)),
        }
    }

    pub fn dtype_name(&self) -> &'static str {
        match &self.data {
            NpyData::U8(_) => "uint8",
            NpyData::F32(_) => "float32",
            NpyData::I64(_) => "int64",
            NpyData::Str(_) => "str",
        }
    }

    /// Encode as the bytes of a `.npy` file (format version 1.0).
    pub fn to_npy_bytes(&self) -> Vec<u8> {
        let shape = match self.shape.len() {
            0 => "()".to_string(),
            1 => format!("({},)", self.shape[0]),
            _ => format!(
                "({})",
                self.shape
                    .iter()
                    .map(|d| d.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let mut header = format!(
            "{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}",
            self.descr()
        );
        // Pad so that magic (6) + version (2) + length (2) + header is a multiple of 64.
        let total = 10 + header.len() + 1;
        header.push_str(&" ".repeat((64 - total % 64) % 64));
        header.push('\n');
        let mut out = Vec::with_capacity(10 + header.len() + self.len() * 8);
        out.extend_from_slice(b"\x93NUMPY\x01\x00");
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        match &self.data {
            NpyData::U8(v) => out.extend_from_slice(v),
            NpyData::F32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            NpyData::I64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            NpyData::Str(s) => {
                s.chars()
                    .for_each(|c| out.extend_from_slice(&(c as u32).to_le_bytes()));
                if s.is_empty() {
                    out.extend_from_slice(&0u32.to_le_bytes());
                }
            }
        }
        out
    }

    /// Decode a `.npy` file; `what` names it in errors.
    pub fn from_npy_bytes(bytes: &[u8], what: &str) -> Result<NpyArray, String> {
        if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
            return Err(format!("{what}: not a .npy array (bad magic)"));
        }
        let (hlen, hstart) = match bytes[6] {
            1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
            2 | 3 if bytes.len() >= 12 => (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            ),
            v => return Err(format!("{what}: unsupported .npy version {v}")),
        };
        let header = bytes
            .get(hstart..hstart + hlen)
            .ok_or_else(|| format!("{what}: truncated .npy header"))?;
        let header =
            std::str::from_utf8(header).map_err(|_| format!("{what}: .npy header is not text"))?;
        let field = |key: &str| -> Result<&str, String> {
            let at = header
                .find(&format!("'{key}':"))
                .ok_or_else(|| format!("{what}: .npy header lacks '{key}'"))?;
            Ok(header[at + key.len() + 3..].trim_start())
        };
        let descr_text = field("descr")?;
        let descr = descr_text
            .strip_prefix('\'')
            .and_then(|s| s.split('\'').next())
            .ok_or_else(|| format!("{what}: bad descr in .npy header"))?;
        if field("fortran_order")?.starts_with("True") {
            return Err(format!("{what}: Fortran-ordered arrays are not supported"));
        }
        let shape_text = field("shape")?;
        let inner = shape_text
            .strip_prefix('(')
            .and_then(|s| s.split(')').next())
            .ok_or_else(|| format!("{what}: bad shape in .npy header"))?;
        let shape = inner
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<usize>()
                    .map_err(|_| format!("{what}: bad shape entry '{s}'"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| format!("{what}: shape {shape:?} too large"))?;
        let body = &bytes[hstart + hlen..];
        let need = |size: usize| -> Result<&[u8], String> {
            let n = count
                .checked_mul(size)
                .ok_or_else(|| format!("{what}: shape {shape:?} too large"))?;
            body.get(..n).ok_or_else(|| {
                format!(
                    "{what}: truncated data: {} of {n} bytes for shape {shape:?}",
                    body.len()
                )
            })
        };
        let data = match descr {
            "|u1" | "<u1" => NpyData::U8(need(1)?.to_vec()),
            "<f4" => NpyData::F32(
                need(4)?
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            ),
            "<i8" => NpyData::I64(
                need(8)?
                    .chunks_exact(8)
                    .map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                    .collect(),
            ),
            d if d.starts_with("<U") => {
                let n: usize = d[2..]
                    .parse()
                    .map_err(|_| format!("{what}: bad string dtype {d}"))?;
                if !shape.is_empty() {
                    return Err(format!(
                        "{what}: only scalar strings are supported, got shape {shape:?}"
                    ));
                }
                let raw = n
                    .checked_mul(4)
                    .and_then(|len| body.get(..len))
                    .ok_or_else(|| format!("{what}: truncated string"))?;
                let s: String = raw
                    .chunks_exact(4)
                    .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .take_while(|&u| u != 0)
                    .map(|u| {
                        char::from_u32(u)
                            .ok_or_else(|| format!("{what}: invalid character in string"))
                    })
                    .collect::<Result<_, _>>()?;
                NpyData::Str(s)
            }
            d => return Err(format!("{what}: unsupported dtype '{d}'")),
        };
        Ok(NpyArray { shape, data })
    }
}

pub use crate::io::temp_path;

/// Writes to `path` atomically ([`crate::io::write_atomic_with`]), creating
/// its folder first; errors name the path.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), SimError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| SimError::io(dir, e))?;
    }
    crate::io::write_atomic_with(path, write).map_err(|e| SimError::io(path, e))
}

/// Write arrays to an `.npz` (deflate-compressed, as `np.savez_compressed`).
pub fn write_npz(path: &Path, arrays: &[(&str, &NpyArray)]) -> Result<(), SimError> {
    write_atomic(path, |f| {
        let mut zip = ZipWriter::new(std::io::BufWriter::new(f));
        let opts = SimpleFileOptions::default()
            .compression_method(CompressionMethod::Deflated)
            .compression_level(Some(1))
            .large_file(true);
        for (name, array) in arrays {
            zip.start_file(format!("{name}.npy"), opts)
                .map_err(std::io::Error::other)?;
            zip.write_all(&array.to_npy_bytes())?;
        }
        let mut inner = zip.finish().map_err(std::io::Error::other)?;
        inner.flush()
    })
}

/// Read every array of an `.npz`.
pub fn read_npz(path: &Path) -> Result<BTreeMap<String, NpyArray>, SimError> {
    read_npz_arrays(path, None)
}

/// Read the arrays named in `wanted` (every array: `None`) of an `.npz`;
/// the others are skipped undecoded. No entry's header is trusted: each
/// entry's declared size is checked against what its compressed bytes can
/// hold and all of them together against the memory available before a
/// byte is allocated, and an entry is never read past its declared size.
pub fn read_npz_arrays(
    path: &Path,
    wanted: Option<&[&str]>,
) -> Result<BTreeMap<String, NpyArray>, SimError> {
    let file = std::fs::File::open(path).map_err(|e| SimError::io(path, e))?;
    let len = file.metadata().map_err(|e| SimError::io(path, e))?.len();
    read_npz_from(std::io::BufReader::new(file), len, path, wanted)
}

/// Deflate expands at most about 1032:1; an entry claiming more than this
/// over its compressed size lies.
const MAX_DEFLATE_RATIO: u64 = 1100;

fn read_npz_from<R: Read + Seek>(
    reader: R,
    file_len: u64,
    path: &Path,
    wanted: Option<&[&str]>,
) -> Result<BTreeMap<String, NpyArray>, SimError> {
    let mut zip = ZipArchive::new(reader)
        .map_err(|e| SimError::file(path, format!("not a readable .npz archive ({e})")))?;
    let key_of = |name: &str| name.strip_suffix(".npy").unwrap_or(name).to_string();
    let is_wanted = |key: &str| wanted.is_none_or(|w| w.contains(&key));
    // First pass: the entries to decode, their declared sizes checked.
    let mut total = 0u64;
    let mut chosen = Vec::new();
    for i in 0..zip.len() {
        let entry = zip
            .by_index_raw(i)
            .map_err(|e| SimError::file(path, format!("entry {i}: {e}")))?;
        let name = entry
            .name()
            .map_err(|e| SimError::file(path, format!("entry {i}: {e}")))?
            .to_string();
        if !is_wanted(&key_of(&name)) {
            continue;
        }
        let (size, packed) = (entry.size(), entry.compressed_size());
        if packed > file_len {
            return Err(SimError::file(
                path,
                format!(
                    "entry '{name}' declares {packed} compressed bytes in a file of {file_len}: not a real archive"
                ),
            ));
        }
        let most = packed
            .saturating_mul(MAX_DEFLATE_RATIO)
            .saturating_add(1024);
        if size > most {
            return Err(SimError::file(
                path,
                format!(
                    "entry '{name}' declares {size} bytes from {packed} compressed: not a real archive"
                ),
            ));
        }
        total = total.saturating_add(size);
        chosen.push((i, name));
    }
    crate::limits::check_fits(&format!("reading {}", path.display()), Some(total))
        .map_err(|e| SimError::file(path, e.to_string()))?;
    let mut out = BTreeMap::new();
    for (i, name) in chosen {
        let entry = zip
            .by_index(i)
            .map_err(|e| SimError::file(path, format!("entry {i}: {e}")))?;
        let key = key_of(&name);
        let size = entry.size();
        let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
        // One byte past the declared size tells a lying header.
        entry
            .take(size.saturating_add(1))
            .read_to_end(&mut bytes)
            .map_err(|e| {
                SimError::file(
                    path,
                    format!("entry '{name}' is corrupt or truncated ({e})"),
                )
            })?;
        let got = bytes.len() as u64;
        if got != size {
            return Err(SimError::file(
                path,
                if got > size {
                    format!("entry '{name}' holds more than the {size} bytes it declares")
                } else {
                    format!("entry '{name}' is truncated: {got} of the {size} bytes it declares")
                },
            ));
        }
        let array = NpyArray::from_npy_bytes(&bytes, &name).map_err(|m| SimError::file(path, m))?;
        out.insert(key, array);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trip_all_dtypes() {
        let arrays = [
            NpyArray::u8(vec![2, 3], vec![1, 2, 3, 4, 5, 255]),
            NpyArray::f32(vec![4], vec![0.5, -1.0, f32::MAX, 1e-20]),
            NpyArray::i64(vec![1, 2], vec![-7, 1 << 40]),
            NpyArray::string("{\"env\": \"block-s\", \"ü\": 1}"),
            NpyArray::string(""),
        ];
        for a in &arrays {
            let bytes = a.to_npy_bytes();
            let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
            assert_eq!((10 + header_len) % 64, 0, "header must be 64-aligned");
            assert_eq!(&NpyArray::from_npy_bytes(&bytes, "x").unwrap(), a);
        }
    }

    #[test]
    fn npz_round_trip_and_truncation_is_an_error() {
        let dir = std::env::temp_dir().join(format!("elast-npz-{}", std::process::id()));
        let path = dir.join("a.npz");
        let frames = NpyArray::u8(
            vec![10, 8, 8, 3],
            (0..1920).map(|i| (i % 251) as u8).collect(),
        );
        let meta = NpyArray::string("{}");
        write_npz(&path, &[("frames", &frames), ("metadata", &meta)]).unwrap();
        let back = read_npz(&path).unwrap();
        assert_eq!(back["frames"], frames);
        assert_eq!(back["metadata"], meta);
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.join("cut.npz");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_npz(&cut).unwrap_err().to_string();
        assert!(e.contains("cut.npz"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// An archive of one array whose headers are rewritten to declare
    /// `size` uncompressed bytes (a zip bomb's or a forger's header).
    fn lying_archive(dir: &Path, size: u32) -> std::path::PathBuf {
        let path = dir.join(format!("lie-{size}.npz"));
        let a = NpyArray::u8(vec![64], vec![7; 64]);
        write_npz(&path, &[("frames", &a)]).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // Uncompressed size: offset 22 of a local header, 24 of a central one.
        for (sig, at) in [(0x04034b50u32, 22), (0x02014b50, 24)] {
            let pos = (0..bytes.len() - 4)
                .find(|&i| bytes[i..i + 4] == sig.to_le_bytes())
                .unwrap();
            bytes[pos + at..pos + at + 4].copy_from_slice(&size.to_le_bytes());
        }
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn declared_sizes_are_checked_before_anything_is_allocated() {
        let dir = std::env::temp_dir().join(format!("elast-npz-lie-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Far more than deflate can make of a few dozen bytes.
        let e = read_npz(&lying_archive(&dir, u32::MAX - 1))
            .unwrap_err()
            .to_string();
        assert!(e.contains("declares") && e.contains("frames.npy"), "{e}");
        // Plausible, but not what the entry holds.
        let e = read_npz(&lying_archive(&dir, 100_000))
            .unwrap_err()
            .to_string();
        assert!(e.contains("frames.npy"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn shapes_whose_product_overflows_are_errors() {
        let mut bytes = NpyArray::u8(vec![1], vec![0]).to_npy_bytes();
        let at = bytes.windows(4).position(|w| w == b"(1,)").unwrap();
        let huge = b"(99999999999,99999999999,)";
        // Keep the header length: overwrite the padding after the shape.
        bytes.splice(at..at + 4, huge.iter().copied());
        bytes.drain(at + huge.len()..at + huge.len() + huge.len() - 4);
        let e = NpyArray::from_npy_bytes(&bytes, "x").unwrap_err();
        assert!(e.contains("too large"), "{e}");
    }

    #[test]
    fn only_the_wanted_arrays_are_decoded() {
        let dir = std::env::temp_dir().join(format!("elast-npz-want-{}", std::process::id()));
        let path = dir.join("a.npz");
        let (a, b) = (NpyArray::u8(vec![2], vec![1, 2]), NpyArray::string("x"));
        write_npz(&path, &[("a", &a), ("b", &b)]).unwrap();
        let got = read_npz_arrays(&path, Some(&["b"])).unwrap();
        assert_eq!(got.keys().collect::<Vec<_>>(), ["b"]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
