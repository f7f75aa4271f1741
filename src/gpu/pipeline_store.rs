//! Pipelines shared by every user of one device, and the driver's pipeline
//! cache on disk.
//!
//! A pipeline is created once per process and device for each distinct
//! (SPIR-V of every stage, specialization constants, set layouts' bindings,
//! fixed-function state) and handed to every renderer that asks for it:
//! two renderers on one `Gpu` (the tests' shared context, the bench's
//! alternating runs) compile nothing twice. The store owns the Vulkan
//! objects; they go with the device (`GpuShared`'s drop), after every
//! renderer.
//!
//! Pipelines are created through a `VkPipelineCache` loaded from a file
//! (`pipelines-VENDOR-DEVICE-UUID.bin`) in the cache directory:
//! `RTVG_PIPELINE_CACHE` (a directory, or `off`), else
//! `$XDG_CACHE_HOME/rtvg`, else `~/.cache/rtvg`; the tests use `target/`.
//! The file is checked on load (rtvg's own header with length and checksum,
//! then Vulkan's header against this device and driver); a damaged or
//! foreign file is ignored with a note and rewritten at exit.

use super::GpuShared;
use ash::vk;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// What makes two pipelines the same.
#[derive(Clone, PartialEq, Eq, Hash)]
pub(crate) struct PipelineKey {
    /// Per stage: length and content hash of the SPIR-V.
    pub stages: Vec<(usize, u64)>,
    pub spec: Vec<(u32, u32)>,
    /// Per set: its number and its bindings (name, binding, kind).
    pub sets: Vec<(u32, Vec<(&'static str, u32, u32)>)>,
    /// Fixed-function state of a graphics pipeline (its Debug text).
    pub graphics: Option<String>,
}

pub(crate) fn spirv_hash(spv: &[u8]) -> (usize, u64) {
    // FNV-1a over the words: the key of a module within one process.
    let mut h: u64 = 0xcbf29ce484222325;
    for c in spv.chunks(8) {
        let mut w = [0u8; 8];
        w[..c.len()].copy_from_slice(c);
        h ^= u64::from_le_bytes(w);
        h = h.wrapping_mul(0x100000001b3);
        h ^= h >> 29;
    }
    (spv.len(), h)
}

/// A pipeline and its layout, destroyed when the last user and the store
/// let go (the store holds one until the device goes).
pub(crate) struct PipelineObject {
    device: ash::Device,
    pub raw: vk::Pipeline,
    pub layout: vk::PipelineLayout,
}

impl PipelineObject {
    pub fn new(device: &ash::Device, raw: vk::Pipeline, layout: vk::PipelineLayout) -> Self {
        PipelineObject {
            device: device.clone(),
            raw,
            layout,
        }
    }
}

impl Drop for PipelineObject {
    fn drop(&mut self) {
        unsafe {
            self.device.destroy_pipeline(self.raw, None);
            self.device.destroy_pipeline_layout(self.layout, None);
        }
    }
}

/// How the store has done so far (`rtvg render --verbose`, tests).
#[derive(Clone, Copy, Debug, Default)]
pub struct PipelineStats {
    /// Pipelines created (each one driver compile).
    pub created: u64,
    /// Requests served by a pipeline created before.
    pub reused: u64,
    /// Seconds spent creating pipelines.
    pub create_seconds: f64,
    /// Bytes of driver cache loaded from disk (0: none or ignored).
    pub disk_bytes_loaded: u64,
}

pub(crate) struct PipelineStore {
    pub cache: vk::PipelineCache,
    file: Option<PathBuf>,
    map: Mutex<HashMap<PipelineKey, Arc<PipelineObject>>>,
    created: AtomicU64,
    reused: AtomicU64,
    create_nanos: AtomicU64,
    /// `created` when the file was last written.
    saved_at: AtomicU64,
    loaded: u64,
}

/// rtvg's header before the driver's data: magic, data length, checksum.
const MAGIC: &[u8; 8] = b"RTVGPC01";

fn checksum(data: &[u8]) -> u64 {
    spirv_hash(data).1 ^ data.len() as u64
}

/// The directory of the pipeline cache file, or None when it is off.
pub fn cache_dir(explicit: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = explicit {
        return Some(p.to_path_buf());
    }
    match std::env::var_os("RTVG_PIPELINE_CACHE") {
        Some(v) if v == "off" || v == "0" => return None,
        Some(v) if !v.is_empty() => return Some(PathBuf::from(v)),
        _ => {}
    }
    if let Some(x) = std::env::var_os("XDG_CACHE_HOME").filter(|v| !v.is_empty()) {
        return Some(PathBuf::from(x).join("rtvg"));
    }
    std::env::var_os("HOME")
        .filter(|v| !v.is_empty())
        .map(|h| PathBuf::from(h).join(".cache").join("rtvg"))
}

/// Why the driver data does not belong to this device, if it does not.
fn check_vk_header(data: &[u8], props: &vk::PhysicalDeviceProperties) -> Result<(), String> {
    if data.len() < 32 {
        return Err(format!(
            "{} bytes, shorter than Vulkan's header",
            data.len()
        ));
    }
    let word = |i: usize| u32::from_le_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]]);
    let (size, version, vendor, device) = (word(0), word(4), word(8), word(12));
    if size < 32 || size as usize > data.len() {
        return Err(format!("header size {size}"));
    }
    if version != vk::PipelineCacheHeaderVersion::ONE.as_raw() as u32 {
        return Err(format!("header version {version}"));
    }
    if vendor != props.vendor_id || device != props.device_id {
        return Err(format!(
            "made for device {vendor:04x}:{device:04x}, this is {:04x}:{:04x}",
            props.vendor_id, props.device_id
        ));
    }
    if data[16..32] != props.pipeline_cache_uuid {
        return Err("made by another driver build (pipeline cache UUID differs)".into());
    }
    Ok(())
}

/// The driver data in `bytes` (rtvg's file), or why it cannot be used.
fn unwrap_file(bytes: &[u8], props: &vk::PhysicalDeviceProperties) -> Result<Vec<u8>, String> {
    if bytes.len() < 24 || &bytes[..8] != MAGIC {
        return Err("not an rtvg pipeline cache (bad magic)".into());
    }
    let len = u64::from_le_bytes(bytes[8..16].try_into().unwrap());
    let sum = u64::from_le_bytes(bytes[16..24].try_into().unwrap());
    let data = &bytes[24..];
    if data.len() as u64 != len {
        return Err(format!("truncated: {} of {len} bytes", data.len()));
    }
    if checksum(data) != sum {
        return Err("checksum mismatch (damaged)".into());
    }
    check_vk_header(data, props)?;
    Ok(data.to_vec())
}

impl PipelineStore {
    /// The store, with the driver cache loaded from `dir` when it holds a
    /// valid file for this device.
    pub unsafe fn new(
        device: &ash::Device,
        props: &vk::PhysicalDeviceProperties,
        dir: Option<PathBuf>,
    ) -> Result<Self, vk::Result> {
        let file = dir.map(|d| {
            let uuid: String = props
                .pipeline_cache_uuid
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            d.join(format!(
                "pipelines-{:04x}-{:04x}-{uuid}.bin",
                props.vendor_id, props.device_id
            ))
        });
        let mut initial = Vec::new();
        if let Some(f) = &file {
            match std::fs::read(f) {
                Ok(bytes) => match unwrap_file(&bytes, props) {
                    Ok(d) => initial = d,
                    Err(why) => eprintln!(
                        "rtvg: note: ignoring the pipeline cache {}: {why}; it is rewritten at exit",
                        f.display()
                    ),
                },
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => eprintln!(
                    "rtvg: note: cannot read the pipeline cache {}: {e}",
                    f.display()
                ),
            }
        }
        let info = vk::PipelineCacheCreateInfo::default().initial_data(&initial);
        let cache = match device.create_pipeline_cache(&info, None) {
            Ok(c) => c,
            // A driver that rejects the data it was given: start empty.
            Err(_) if !initial.is_empty() => {
                initial.clear();
                device.create_pipeline_cache(&vk::PipelineCacheCreateInfo::default(), None)?
            }
            Err(e) => return Err(e),
        };
        Ok(PipelineStore {
            cache,
            file,
            map: Mutex::new(HashMap::new()),
            created: AtomicU64::new(0),
            reused: AtomicU64::new(0),
            create_nanos: AtomicU64::new(0),
            saved_at: AtomicU64::new(0),
            loaded: initial.len() as u64,
        })
    }

    pub fn get(&self, key: &PipelineKey) -> Option<Arc<PipelineObject>> {
        let hit = self.map.lock().unwrap().get(key).cloned();
        if hit.is_some() {
            self.reused.fetch_add(1, Ordering::Relaxed);
        }
        hit
    }

    /// Keeps `obj` under `key`, or returns the one another thread stored
    /// first (then `obj` is destroyed).
    pub fn insert(
        &self,
        key: PipelineKey,
        obj: PipelineObject,
        seconds: f64,
        name: &str,
    ) -> Arc<PipelineObject> {
        self.created.fetch_add(1, Ordering::Relaxed);
        if std::env::var_os("RTVG_PIPELINE_TIMES").is_some() {
            eprintln!("rtvg: pipeline '{name}' created in {:.1} ms", seconds * 1e3);
        }
        self.create_nanos
            .fetch_add((seconds * 1e9) as u64, Ordering::Relaxed);
        self.map
            .lock()
            .unwrap()
            .entry(key)
            .or_insert_with(|| Arc::new(obj))
            .clone()
    }

    pub fn stats(&self) -> PipelineStats {
        PipelineStats {
            created: self.created.load(Ordering::Relaxed),
            reused: self.reused.load(Ordering::Relaxed),
            create_seconds: self.create_nanos.load(Ordering::Relaxed) as f64 * 1e-9,
            disk_bytes_loaded: self.loaded,
        }
    }

    /// Writes the driver cache to its file when pipelines were created
    /// since the last write.
    pub fn save(&self, device: &ash::Device) {
        let created = self.created.load(Ordering::Relaxed);
        if self.saved_at.swap(created, Ordering::Relaxed) == created {
            return;
        }
        if let Some(f) = &self.file {
            if let Ok(data) = unsafe { device.get_pipeline_cache_data(self.cache) } {
                if let Err(e) = write_file(f, &data) {
                    eprintln!(
                        "rtvg: note: cannot write the pipeline cache {}: {e}",
                        f.display()
                    );
                }
            }
        }
    }

    /// Destroys every pipeline and writes the driver cache to its file;
    /// called by `GpuShared`'s drop while the device is alive.
    pub unsafe fn destroy(&mut self, device: &ash::Device) {
        self.map.lock().unwrap().clear();
        self.save(device);
        device.destroy_pipeline_cache(self.cache, None);
        self.cache = vk::PipelineCache::null();
    }
}

/// Writes the file under a temporary name, then renames it: processes
/// that exit together leave one whole file.
fn write_file(f: &Path, data: &[u8]) -> std::io::Result<()> {
    if let Some(d) = f.parent() {
        std::fs::create_dir_all(d)?;
    }
    let mut bytes = Vec::with_capacity(data.len() + 24);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&(data.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&checksum(data).to_le_bytes());
    bytes.extend_from_slice(data);
    let tmp = f.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, &bytes)?;
    std::fs::rename(&tmp, f)
}

impl GpuShared {
    /// How pipeline creation has gone on this device.
    pub fn pipeline_stats(&self) -> PipelineStats {
        self.pipelines.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props() -> vk::PhysicalDeviceProperties {
        let mut p = vk::PhysicalDeviceProperties::default();
        p.vendor_id = 0x10005;
        p.device_id = 7;
        p.pipeline_cache_uuid = [3; 16];
        p
    }

    fn driver_data(p: &vk::PhysicalDeviceProperties) -> Vec<u8> {
        let mut d = Vec::new();
        d.extend_from_slice(&32u32.to_le_bytes());
        d.extend_from_slice(&1u32.to_le_bytes());
        d.extend_from_slice(&p.vendor_id.to_le_bytes());
        d.extend_from_slice(&p.device_id.to_le_bytes());
        d.extend_from_slice(&p.pipeline_cache_uuid);
        d.extend_from_slice(b"driver payload");
        d
    }

    #[test]
    fn cache_file_round_trip_and_damage() {
        let p = props();
        let dir = std::env::temp_dir().join(format!("rtvg-pc-test-{}", std::process::id()));
        let f = dir.join("x.bin");
        let data = driver_data(&p);
        write_file(&f, &data).unwrap();
        let bytes = std::fs::read(&f).unwrap();
        assert_eq!(unwrap_file(&bytes, &p).unwrap(), data);
        // Truncated, flipped, foreign device, foreign driver build, not ours.
        let e = unwrap_file(&bytes[..bytes.len() - 3], &p).unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let mut flipped = bytes.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert!(unwrap_file(&flipped, &p).unwrap_err().contains("checksum"));
        let mut other = p;
        other.device_id = 8;
        assert!(unwrap_file(&bytes, &other).unwrap_err().contains("device"));
        let mut other = p;
        other.pipeline_cache_uuid[0] = 9;
        assert!(unwrap_file(&bytes, &other).unwrap_err().contains("UUID"));
        assert!(unwrap_file(b"garbage garbage garbage garbage", &p)
            .unwrap_err()
            .contains("magic"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn spirv_hash_sees_every_byte() {
        let a = vec![1u8; 100];
        let mut b = a.clone();
        b[99] = 2;
        assert_ne!(spirv_hash(&a), spirv_hash(&b));
        assert_ne!(spirv_hash(&a[..96]), spirv_hash(&a));
    }
}
