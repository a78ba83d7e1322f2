//! Named parameters and buffers (a PyTorch-style state dict) and safetensors
//! checkpoints with exactly those names.

use std::collections::BTreeMap;
use std::path::Path;

use safetensors::SafeTensors;
use safetensors::tensor::{Dtype, TensorView};

use crate::error::{NnError, Result};
use crate::tensor::{Labels, Tensor};

/// Whether an entry is trained by the optimiser or is a BN running statistic.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamKind {
    /// Conv weight/bias, BN weight/bias.
    Trainable,
    /// BN `running_mean` / `running_var`.
    Buffer,
}

/// A state dict: every parameter and buffer of a model by its PyTorch name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamStore {
    entries: BTreeMap<String, (Tensor, ParamKind)>,
}

impl ParamStore {
    /// Empty store.
    pub fn new() -> Self {
        Self::default()
    }
    /// Inserts (or replaces) an entry.
    pub fn insert(&mut self, name: impl Into<String>, t: Tensor, kind: ParamKind) {
        self.entries.insert(name.into(), (t, kind));
    }
    /// The tensor named `name`.
    pub fn get(&self, name: &str) -> Result<&Tensor> {
        self.entries
            .get(name)
            .map(|e| &e.0)
            .ok_or_else(|| NnError::Invalid(format!("no parameter named `{name}`")))
    }
    /// Mutable access to the tensor named `name`.
    pub fn get_mut(&mut self, name: &str) -> Result<&mut Tensor> {
        self.entries
            .get_mut(name)
            .map(|e| &mut e.0)
            .ok_or_else(|| NnError::Invalid(format!("no parameter named `{name}`")))
    }
    /// Kind of the entry `name`, if present.
    pub fn kind(&self, name: &str) -> Option<ParamKind> {
        self.entries.get(name).map(|e| e.1)
    }
    /// All entries in name order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Tensor, ParamKind)> {
        self.entries
            .iter()
            .map(|(k, (t, kind))| (k.as_str(), t, *kind))
    }
    /// All entries in name order, mutably.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (&str, &mut Tensor, ParamKind)> {
        self.entries
            .iter_mut()
            .map(|(k, (t, kind))| (k.as_str(), t, *kind))
    }
    /// Names of the trainable entries.
    pub fn trainable_names(&self) -> Vec<String> {
        self.iter()
            .filter(|e| e.2 == ParamKind::Trainable)
            .map(|e| e.0.to_string())
            .collect()
    }
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
    /// (tensor count, value count) of the entries of `kind`.
    pub fn count(&self, kind: ParamKind) -> (usize, usize) {
        self.iter()
            .filter(|e| e.2 == kind)
            .fold((0, 0), |(n, v), e| (n + 1, v + e.1.len()))
    }

    /// Replaces every entry's value with the tensor of the same name read
    /// through `lookup` (name → tensor). Checks every name (a missing one is
    /// reported first), then every shape, and changes nothing on error. With `strict`, names that `extra` lists
    /// but the model lacks are reported too.
    pub fn assign_from(
        &mut self,
        file: &str,
        lookup: impl Fn(&str) -> Option<Tensor>,
        extra: &[String],
        strict: bool,
    ) -> Result<()> {
        let mut found = Vec::with_capacity(self.entries.len());
        for (name, (t, _)) in &self.entries {
            let Some(v) = lookup(name) else {
                return Err(NnError::MissingTensor {
                    file: file.into(),
                    name: name.clone(),
                    expected: t.shape().to_vec(),
                });
            };
            found.push((name, t, v));
        }
        let mut staged = Vec::with_capacity(found.len());
        for (name, t, v) in found {
            if v.shape() != t.shape() {
                return Err(NnError::WrongShape {
                    file: file.into(),
                    name: name.clone(),
                    expected: t.shape().to_vec(),
                    got: v.shape().to_vec(),
                });
            }
            staged.push((name.clone(), v));
        }
        if strict
            && let Some(x) = extra
                .iter()
                .find(|n| !self.entries.contains_key(n.as_str()))
        {
            return Err(NnError::UnexpectedTensor {
                file: file.into(),
                name: x.clone(),
            });
        }
        for (name, v) in staged {
            self.entries.get_mut(&name).expect("checked").0 = v;
        }
        Ok(())
    }

    /// Writes every entry as an F32 tensor under its name.
    pub fn save_safetensors(
        &self,
        path: &Path,
        metadata: Option<BTreeMap<String, String>>,
    ) -> Result<()> {
        let map: BTreeMap<String, Tensor> = self
            .iter()
            .map(|(k, t, _)| (k.to_string(), t.clone()))
            .collect();
        write_safetensors(path, &map, metadata)
    }

    /// Loads every entry from a safetensors checkpoint written with these
    /// names (ours or PyTorch's `state_dict`, `num_batches_tracked` ignored).
    /// Every name and shape is checked; a missing, misshapen, or (with
    /// `strict`) unknown tensor is a typed error naming it, and so is a
    /// tensor holding NaN or an infinity ([`NnError::NonFinite`]).
    pub fn load_safetensors(&mut self, path: &Path, strict: bool) -> Result<()> {
        let bytes = read_file(path)?;
        let file = path.display().to_string();
        let st = SafeTensors::deserialize(&bytes).map_err(|e| st_read_err(&file, &bytes, e))?;
        let names: Vec<String> = st
            .names()
            .into_iter()
            .filter(|n| !n.ends_with("num_batches_tracked"))
            .cloned()
            .collect();
        let mut found = BTreeMap::new();
        for name in self.entries.keys() {
            if let Ok(v) = st.tensor(name) {
                let t = view_to_tensor(&file, name, &v)?;
                if let Some((index, &value)) =
                    t.data().iter().enumerate().find(|(_, x)| !x.is_finite())
                {
                    return Err(NnError::NonFinite {
                        file,
                        name: name.clone(),
                        index,
                        value,
                    });
                }
                found.insert(name.clone(), t);
            }
        }
        self.assign_from(&file, |name| found.get(name).cloned(), &names, strict)
    }
}

/// A safetensors reading error, with the tensor and field at fault when
/// the header says which ([`header_fault`]): the crate's own errors
/// (`TensorInvalidInfo`, `InvalidOffset`) do not name the tensor.
pub(crate) fn st_read_err(path: &str, bytes: &[u8], e: impl std::fmt::Display) -> NnError {
    match header_fault(bytes) {
        Some(why) => st_err(path, format!("{e}: {why}")),
        None => st_err(path, e),
    }
}

/// The first inconsistent entry of a safetensors header: a tensor whose
/// dtype is unknown, whose shape does not fit its byte range, or whose
/// range leaves the data section or overlaps the one before.
pub fn header_fault(bytes: &[u8]) -> Option<String> {
    let n = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?);
    let n = usize::try_from(n).ok()?;
    let Some(header) = bytes.get(8..8usize.checked_add(n)?) else {
        return Some(format!(
            "the header claims {n} bytes but the file has {} after the length",
            bytes.len().saturating_sub(8)
        ));
    };
    let data_len = (bytes.len() - 8 - n) as u64;
    let v: serde_json::Value = match serde_json::from_slice(header) {
        Ok(v) => v,
        Err(e) => return Some(format!("the header is not JSON: {e}")),
    };
    let obj = v.as_object()?;
    let mut ranges: Vec<(u64, u64, &str)> = Vec::new();
    for (name, t) in obj {
        if name == "__metadata__" {
            continue;
        }
        let size = match t["dtype"].as_str() {
            Some("F64" | "I64" | "U64") => 8,
            Some("F32" | "I32" | "U32") => 4,
            Some("F16" | "BF16" | "I16" | "U16") => 2,
            Some("U8" | "I8" | "BOOL" | "F8_E4M3" | "F8_E5M2") => 1,
            other => {
                return Some(format!(
                    "tensor `{name}`: field `dtype` is {other:?}, not a known dtype"
                ));
            }
        };
        let shape: Option<Vec<u64>> = t["shape"]
            .as_array()
            .and_then(|a| a.iter().map(serde_json::Value::as_u64).collect());
        let Some(shape) = shape else {
            return Some(format!(
                "tensor `{name}`: field `shape` is not a list of sizes"
            ));
        };
        let offs: Option<Vec<u64>> = t["data_offsets"]
            .as_array()
            .and_then(|a| a.iter().map(serde_json::Value::as_u64).collect());
        let Some([a, b]) = offs.as_deref().and_then(|o| <[u64; 2]>::try_from(o).ok()) else {
            return Some(format!(
                "tensor `{name}`: field `data_offsets` is not [start, end]"
            ));
        };
        let want = shape
            .iter()
            .try_fold(size, |acc: u64, &d| acc.checked_mul(d));
        if b < a || want != Some(b - a) {
            return Some(format!(
                "tensor `{name}`: shape {shape:?} of {size}-byte elements needs {} bytes, data_offsets [{a}, {b}] hold {}",
                want.map_or("more than 2^64".into(), |w| w.to_string()),
                b.saturating_sub(a)
            ));
        }
        if b > data_len {
            return Some(format!(
                "tensor `{name}`: data_offsets [{a}, {b}] run past the {data_len}-byte data section"
            ));
        }
        ranges.push((a, b, name));
    }
    ranges.sort();
    for w in ranges.windows(2) {
        if w[1].0 < w[0].1 {
            return Some(format!("tensor `{}` overlaps tensor `{}`", w[1].2, w[0].2));
        }
    }
    None
}

pub(crate) fn st_err(path: &str, e: impl std::fmt::Display) -> NnError {
    NnError::Safetensors {
        path: path.into(),
        message: e.to_string(),
    }
}

pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| NnError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Converts an F32 or F64 view into a tensor.
pub(crate) fn view_to_tensor(file: &str, name: &str, v: &TensorView<'_>) -> Result<Tensor> {
    let d = v.data();
    let data: Vec<f32> = match v.dtype() {
        Dtype::F32 => d
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
        Dtype::F64 => d
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
            .collect(),
        other => {
            return Err(NnError::WrongDtype {
                file: file.into(),
                name: name.into(),
                dtype: format!("{other:?}"),
                expected: "F32 or F64".into(),
            });
        }
    };
    Tensor::new(v.shape(), data)
}

/// Converts an I64 view into labels.
pub(crate) fn view_to_labels(file: &str, name: &str, v: &TensorView<'_>) -> Result<Labels> {
    if v.dtype() != Dtype::I64 {
        return Err(NnError::WrongDtype {
            file: file.into(),
            name: name.into(),
            dtype: format!("{:?}", v.dtype()),
            expected: "I64".into(),
        });
    }
    let data = v
        .data()
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect();
    Labels::new(v.shape(), data)
}

/// `bytes` (a safetensors file without metadata, as `safetensors::serialize`
/// writes it) with `metadata` added to its header in key order. The crate
/// takes the metadata as a `HashMap`, whose order changes from run to run,
/// so identical models would be written with different bytes; written this
/// way, the same tensors and metadata always give the same file.
fn with_metadata(
    bytes: Vec<u8>,
    metadata: &BTreeMap<String, String>,
) -> std::result::Result<Vec<u8>, String> {
    let n = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as usize)
        .ok_or("a safetensors buffer shorter than its 8-byte header length")?;
    let header = bytes
        .get(8..8 + n)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or("a safetensors header that is not UTF-8 text of its stated length")?
        .trim_end();
    let rest = header
        .strip_prefix('{')
        .ok_or("a safetensors header that is not a JSON object")?;
    let meta = serde_json::to_string(metadata).map_err(|e| e.to_string())?;
    let mut new = if rest.trim() == "}" {
        format!("{{\"__metadata__\":{meta}}}")
    } else {
        format!("{{\"__metadata__\":{meta},{rest}")
    };
    // The header is padded with spaces to a multiple of 8 bytes.
    while new.len() % 8 != 0 {
        new.push(' ');
    }
    let mut out = Vec::with_capacity(8 + new.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(new.len() as u64).to_le_bytes());
    out.extend_from_slice(new.as_bytes());
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

/// Writes named f32 tensors to a safetensors file, atomically: a temporary
/// file beside it (`tempfile`, the crate `l2m_core::fsio` is built on; this
/// crate depends on no other l2m crate), synced, then renamed into place.
pub fn write_safetensors(
    path: &Path,
    tensors: &BTreeMap<String, Tensor>,
    metadata: Option<BTreeMap<String, String>>,
) -> Result<()> {
    let file = path.display().to_string();
    let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = tensors
        .iter()
        .map(|(k, t)| {
            (
                k.clone(),
                t.data().iter().flat_map(|v| v.to_le_bytes()).collect(),
                t.shape().to_vec(),
            )
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(k, b, s)| TensorView::new(Dtype::F32, s.clone(), b).map(|v| (k.clone(), v)))
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| st_err(&file, e))?;
    let out = safetensors::serialize(views, &None).map_err(|e| st_err(&file, e))?;
    let out = match &metadata {
        Some(m) => with_metadata(out, m).map_err(|message| st_err(&file, message))?,
        None => out,
    };
    let io = |source| NnError::Io {
        path: file.clone(),
        source,
    };
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // A prefix per destination, `.{file name}.`, as `l2m_core::fsio`'s
    // atomic files: the temporary a killed write left is removed here when
    // the same file is written again.
    let prefix = format!(
        ".{}.",
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    );
    remove_stale_temporaries(folder, &prefix);
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    // An ordinary file's mode (0o666 less the umask), not 0o600.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(folder).map_err(io)?;
    std::io::Write::write_all(&mut tmp, &out).map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// Removes `folder`'s `{prefix}` + six random letters or digits + `.tmp`
/// files: what a killed write of the same destination left (the rule of
/// `l2m_core::fsio::remove_stale_temporaries`; this crate does not depend
/// on `l2m-core`).
fn remove_stale_temporaries(folder: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let stale = name
            .to_str()
            .and_then(|n| n.strip_prefix(prefix))
            .and_then(|r| r.strip_suffix(".tmp"))
            .is_some_and(|r| r.len() == 6 && r.bytes().all(|b| b.is_ascii_alphanumeric()));
        if stale && e.file_type().is_ok_and(|t| t.is_file()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_killed_writes_temporary_is_removed_by_the_next_write() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("member_0.safetensors");
        let stale = dir.path().join(".member_0.safetensors.Q1w2E3.tmp");
        let other = dir.path().join(".member_1.safetensors.Q1w2E3.tmp");
        std::fs::write(&stale, b"torn").unwrap();
        std::fs::write(&other, b"torn").unwrap();
        let mut tensors = BTreeMap::new();
        tensors.insert("w".to_string(), Tensor::full(&[2], 1.0));
        write_safetensors(&p, &tensors, None).unwrap();
        assert!(!stale.exists() && other.exists() && p.exists());
    }

    /// The same tensors and metadata give the same bytes, and safetensors
    /// reads the metadata and the tensors back.
    #[test]
    fn safetensors_files_are_byte_for_byte_reproducible() {
        let dir = tempfile::tempdir().unwrap();
        let mut tensors = BTreeMap::new();
        tensors.insert("b.weight".to_string(), Tensor::full(&[2, 3], 0.5));
        tensors.insert("a.bias".to_string(), Tensor::full(&[3], -1.0));
        let meta: BTreeMap<String, String> = (0..20)
            .map(|i| (format!("key{i}"), format!("value \"{i}\"")))
            .collect();
        let (p1, p2) = (
            dir.path().join("1.safetensors"),
            dir.path().join("2.safetensors"),
        );
        write_safetensors(&p1, &tensors, Some(meta.clone())).unwrap();
        write_safetensors(&p2, &tensors, Some(meta.clone())).unwrap();
        let (b1, b2) = (std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
        assert_eq!(b1, b2);
        let (n, header) = SafeTensors::read_metadata(&b1).unwrap();
        assert_eq!(n % 8, 0);
        let got: BTreeMap<String, String> =
            header.metadata().clone().unwrap().into_iter().collect();
        assert_eq!(got, meta);
        let st = SafeTensors::deserialize(&b1).unwrap();
        let t = view_to_tensor("x", "b.weight", &st.tensor("b.weight").unwrap()).unwrap();
        assert_eq!(t.shape(), &[2, 3]);
        assert!(t.data().iter().all(|&v| v == 0.5));
        // Without metadata, and with no tensors at all.
        write_safetensors(&p1, &tensors, None).unwrap();
        assert!(SafeTensors::deserialize(&std::fs::read(&p1).unwrap()).is_ok());
        write_safetensors(&p2, &BTreeMap::new(), Some(meta)).unwrap();
        let b = std::fs::read(&p2).unwrap();
        assert!(
            SafeTensors::read_metadata(&b)
                .unwrap()
                .1
                .metadata()
                .is_some()
        );
    }
}
