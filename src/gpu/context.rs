//! Instance, device selection, validation messenger, allocator and command
//! submission.

use super::{vk_err, GpuError, GpuResult};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use std::ffi::{c_void, CStr, CString};
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Options for creating the GPU context.
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Enable the Khronos validation layer with synchronization validation.
    pub validate: bool,
    /// Device index or case-insensitive name substring; `None` picks a
    /// discrete or integrated GPU first and lavapipe otherwise.
    pub device: Option<String>,
    /// Directory of the driver's pipeline cache file; `None`: the default
    /// (`RTVG_PIPELINE_CACHE`, else the user's cache directory;
    /// `pipeline_store.rs`).
    pub pipeline_cache: Option<std::path::PathBuf>,
}

impl GpuOptions {
    /// Options from the environment: `RTVG_VALIDATE=1`, `RTVG_DEVICE=...`.
    pub fn from_env() -> Self {
        let validate = std::env::var("RTVG_VALIDATE")
            .map(|v| !v.is_empty() && v != "0")
            .unwrap_or(false);
        let device = std::env::var("RTVG_DEVICE").ok().filter(|s| !s.is_empty());
        Self {
            validate,
            device,
            pipeline_cache: None,
        }
    }
}

/// Counts of validation messages since the context was created.
#[derive(Default, Debug)]
pub struct ValidationCounters {
    pub errors: AtomicU32,
    pub warnings: AtomicU32,
    pub performance_warnings: AtomicU32,
    pub messages: Mutex<Vec<String>>,
}

/// Validation errors and warnings of every context this process made
/// (the tests' check that tearing a shared context down is clean).
static PROCESS_VALIDATION_MESSAGES: std::sync::atomic::AtomicU64 =
    std::sync::atomic::AtomicU64::new(0);

/// Validation errors and warnings reported so far in this process, by all
/// contexts, teardowns included.
pub fn process_validation_messages() -> u64 {
    PROCESS_VALIDATION_MESSAGES.load(Ordering::SeqCst)
}

/// A snapshot of [`ValidationCounters`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ValidationReport {
    pub enabled: bool,
    pub errors: u32,
    pub warnings: u32,
    pub performance_warnings: u32,
    pub messages: Vec<String>,
}

impl ValidationReport {
    pub fn is_clean(&self) -> bool {
        self.errors == 0 && self.warnings == 0 && self.performance_warnings == 0
    }
}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    let counters = &*(user as *const ValidationCounters);
    let msg = if data.is_null() || (*data).p_message.is_null() {
        String::from("(no message)")
    } else {
        CStr::from_ptr((*data).p_message)
            .to_string_lossy()
            .into_owned()
    };
    let kind = if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        counters.errors.fetch_add(1, Ordering::SeqCst);
        "error"
    } else if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::WARNING) {
        if types.contains(vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE) {
            counters.performance_warnings.fetch_add(1, Ordering::SeqCst);
            "performance warning"
        } else {
            counters.warnings.fetch_add(1, Ordering::SeqCst);
            "warning"
        }
    } else {
        return vk::FALSE;
    };
    PROCESS_VALIDATION_MESSAGES.fetch_add(1, Ordering::SeqCst);
    eprintln!("[validation {kind}] {msg}");
    if let Ok(mut m) = counters.messages.lock() {
        if m.len() < 64 {
            m.push(format!("{kind}: {msg}"));
        }
    }
    vk::FALSE
}

/// What `rtvg devices` prints about one physical device.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    pub kind: String,
    pub api_version: String,
    pub driver_version: u32,
    pub supported: Result<(), String>,
    pub max_image_dimension_3d: u32,
    pub max_storage_buffer_range: u32,
}

/// The shared context every resource keeps alive.
pub struct GpuShared {
    _entry: ash::Entry,
    pub instance: ash::Instance,
    debug_instance: Option<ash::ext::debug_utils::Instance>,
    messenger: vk::DebugUtilsMessengerEXT,
    debug_device: Option<ash::ext::debug_utils::Device>,
    pub physical: vk::PhysicalDevice,
    pub device: ash::Device,
    pub queue: vk::Queue,
    pub queue_family: u32,
    pub allocator: ManuallyDrop<Mutex<Allocator>>,
    pub properties: vk::PhysicalDeviceProperties,
    pub device_name: String,
    pub is_cpu: bool,
    pub timestamp_valid_bits: u32,
    /// fragmentStoresAndAtomics: the fragment-stage ray caster writes its
    /// sample counts to a storage buffer.
    pub fragment_stores: bool,
    counters: Box<ValidationCounters>,
    validation: bool,
    pub(crate) command_pool: Mutex<vk::CommandPool>,
    /// Submissions in flight and objects whose destruction waits for them.
    pub(crate) submits: Mutex<super::frames::SubmitState>,
    /// Every pipeline made on this device, shared by its users, and the
    /// driver's pipeline cache (`pipeline_store.rs`).
    pub(crate) pipelines: ManuallyDrop<super::pipeline_store::PipelineStore>,
}

/// The GPU context: cheap to clone.
#[derive(Clone)]
pub struct Gpu(pub Arc<GpuShared>);

impl std::ops::Deref for Gpu {
    type Target = GpuShared;
    fn deref(&self) -> &GpuShared {
        &self.0
    }
}

fn device_kind(t: vk::PhysicalDeviceType) -> &'static str {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
        vk::PhysicalDeviceType::CPU => "CPU",
        _ => "other",
    }
}

fn rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

unsafe fn check_support(instance: &ash::Instance, pd: vk::PhysicalDevice) -> Result<u32, String> {
    let props = instance.get_physical_device_properties(pd);
    if vk::api_version_major(props.api_version) < 1
        || (vk::api_version_major(props.api_version) == 1
            && vk::api_version_minor(props.api_version) < 3)
    {
        return Err("Vulkan 1.3".into());
    }
    let mut f13 = vk::PhysicalDeviceVulkan13Features::default();
    let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f13);
    instance.get_physical_device_features2(pd, &mut f2);
    if f13.synchronization2 == vk::FALSE {
        return Err("synchronization2".into());
    }
    if f13.dynamic_rendering == vk::FALSE {
        return Err("dynamicRendering".into());
    }
    if f13.maintenance4 == vk::FALSE {
        return Err("maintenance4".into());
    }
    let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
    let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12);
    instance.get_physical_device_features2(pd, &mut f2);
    if f12.buffer_device_address == vk::FALSE {
        return Err("bufferDeviceAddress".into());
    }
    let families = instance.get_physical_device_queue_family_properties(pd);
    families
        .iter()
        .position(|f| {
            f.queue_flags
                .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
        })
        .map(|i| i as u32)
        .ok_or_else(|| "a graphics+compute queue".to_string())
}

fn load_entry() -> GpuResult<ash::Entry> {
    unsafe { ash::Entry::load() }.map_err(|e| GpuError::Loader(e.to_string()))
}

unsafe fn create_instance(entry: &ash::Entry, validate: bool) -> GpuResult<ash::Instance> {
    let app = vk::ApplicationInfo::default()
        .application_name(c"rtvg")
        .engine_name(c"rtvg")
        .api_version(vk::API_VERSION_1_3);
    let mut layers = Vec::new();
    let mut exts: Vec<*const i8> = Vec::new();
    if validate {
        let available = entry
            .enumerate_instance_layer_properties()
            .map_err(vk_err("enumerating instance layers"))?;
        let found = available.iter().any(|l| {
            l.layer_name_as_c_str()
                .map(|n| n == VALIDATION_LAYER)
                .unwrap_or(false)
        });
        if !found {
            return Err(GpuError::NoValidationLayer);
        }
        layers.push(VALIDATION_LAYER.as_ptr());
        exts.push(ash::ext::debug_utils::NAME.as_ptr());
        exts.push(ash::ext::validation_features::NAME.as_ptr());
    } else {
        let available = entry
            .enumerate_instance_extension_properties(None)
            .map_err(vk_err("enumerating instance extensions"))?;
        if available.iter().any(|e| {
            e.extension_name_as_c_str()
                .map(|n| n == ash::ext::debug_utils::NAME)
                .unwrap_or(false)
        }) {
            exts.push(ash::ext::debug_utils::NAME.as_ptr());
        }
    }
    let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
    let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
    let mut info = vk::InstanceCreateInfo::default()
        .application_info(&app)
        .enabled_layer_names(&layers)
        .enabled_extension_names(&exts);
    if validate {
        info = info.push_next(&mut features);
    }
    entry
        .create_instance(&info, None)
        .map_err(vk_err("creating the Vulkan instance"))
}

/// Lists the physical devices (for `rtvg devices`).
pub fn list_devices() -> GpuResult<Vec<DeviceInfo>> {
    let entry = load_entry()?;
    unsafe {
        let instance = create_instance(&entry, false)?;
        let pds = instance.enumerate_physical_devices();
        let out = pds.map(|pds| {
            pds.iter()
                .enumerate()
                .map(|(index, &pd)| {
                    let p = instance.get_physical_device_properties(pd);
                    DeviceInfo {
                        index,
                        name: p
                            .device_name_as_c_str()
                            .unwrap_or(c"?")
                            .to_string_lossy()
                            .into_owned(),
                        kind: device_kind(p.device_type).into(),
                        api_version: format!(
                            "{}.{}.{}",
                            vk::api_version_major(p.api_version),
                            vk::api_version_minor(p.api_version),
                            vk::api_version_patch(p.api_version)
                        ),
                        driver_version: p.driver_version,
                        supported: check_support(&instance, pd).map(|_| ()),
                        max_image_dimension_3d: p.limits.max_image_dimension3_d,
                        max_storage_buffer_range: p.limits.max_storage_buffer_range,
                    }
                })
                .collect()
        });
        instance.destroy_instance(None);
        out.map_err(vk_err("enumerating physical devices"))
    }
}

impl Gpu {
    /// Creates the context: instance (+ validation), device, queue, allocator.
    pub fn new(opts: &GpuOptions) -> GpuResult<Gpu> {
        let entry = load_entry()?;
        unsafe {
            let instance = create_instance(&entry, opts.validate)?;
            // From here on, clean up the instance on any error. The entry
            // (the loaded Vulkan loader) must outlive that cleanup: a clone
            // goes into the context, this one is dropped last.
            match Self::with_instance(entry.clone(), instance.clone(), opts) {
                Ok(g) => Ok(g),
                Err(e) => {
                    instance.destroy_instance(None);
                    Err(e)
                }
            }
        }
    }

    unsafe fn with_instance(
        entry: ash::Entry,
        instance: ash::Instance,
        opts: &GpuOptions,
    ) -> GpuResult<Gpu> {
        let counters = Box::new(ValidationCounters::default());
        let has_debug_utils = opts.validate
            || entry
                .enumerate_instance_extension_properties(None)
                .map(|v| {
                    v.iter().any(|e| {
                        e.extension_name_as_c_str()
                            .map(|n| n == ash::ext::debug_utils::NAME)
                            .unwrap_or(false)
                    })
                })
                .unwrap_or(false);
        let debug_instance =
            has_debug_utils.then(|| ash::ext::debug_utils::Instance::new(&entry, &instance));
        let mut messenger = vk::DebugUtilsMessengerEXT::null();
        if opts.validate {
            let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                        | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(debug_callback))
                .user_data(&*counters as *const ValidationCounters as *mut c_void);
            messenger = debug_instance
                .as_ref()
                .unwrap()
                .create_debug_utils_messenger(&info, None)
                .map_err(vk_err("creating the debug messenger"))?;
        }
        let destroy_messenger = |di: &Option<ash::ext::debug_utils::Instance>| {
            if messenger != vk::DebugUtilsMessengerEXT::null() {
                di.as_ref()
                    .unwrap()
                    .destroy_debug_utils_messenger(messenger, None);
            }
        };

        let pds = instance
            .enumerate_physical_devices()
            .map_err(vk_err("enumerating physical devices"))?;
        if pds.is_empty() {
            destroy_messenger(&debug_instance);
            return Err(GpuError::NoDevice);
        }
        let names: Vec<String> = pds
            .iter()
            .map(|&pd| {
                instance
                    .get_physical_device_properties(pd)
                    .device_name_as_c_str()
                    .unwrap_or(c"?")
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        let chosen = match &opts.device {
            Some(sel) => {
                let by_index = sel.parse::<usize>().ok().filter(|&i| i < pds.len());
                let by_name = names
                    .iter()
                    .position(|n| n.to_lowercase().contains(&sel.to_lowercase()));
                match by_index.or(by_name) {
                    Some(i) => i,
                    None => {
                        destroy_messenger(&debug_instance);
                        return Err(GpuError::NoSuchDevice(sel.clone()));
                    }
                }
            }
            None => {
                let mut order: Vec<usize> = (0..pds.len())
                    .filter(|&i| check_support(&instance, pds[i]).is_ok())
                    .collect();
                order.sort_by_key(|&i| {
                    rank(instance.get_physical_device_properties(pds[i]).device_type)
                });
                match order.first() {
                    Some(&i) => i,
                    None => {
                        destroy_messenger(&debug_instance);
                        return Err(GpuError::Unsupported {
                            device: names.join(", "),
                            feature: check_support(&instance, pds[0]).err().unwrap_or_default(),
                        });
                    }
                }
            }
        };
        let physical = pds[chosen];
        let queue_family = match check_support(&instance, physical) {
            Ok(q) => q,
            Err(feature) => {
                destroy_messenger(&debug_instance);
                return Err(GpuError::Unsupported {
                    device: names[chosen].clone(),
                    feature,
                });
            }
        };
        let properties = instance.get_physical_device_properties(physical);
        let families = instance.get_physical_device_queue_family_properties(physical);
        let timestamp_valid_bits = families[queue_family as usize].timestamp_valid_bits;

        let prio = [1.0f32];
        let qinfo = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&prio)];
        let mut f13 = vk::PhysicalDeviceVulkan13Features::default()
            .synchronization2(true)
            .dynamic_rendering(true)
            .maintenance4(true);
        let supported = instance.get_physical_device_features(physical);
        let fragment_stores = supported.fragment_stores_and_atomics == vk::TRUE;
        let base =
            vk::PhysicalDeviceFeatures::default().fragment_stores_and_atomics(fragment_stores);
        // Device addresses: the shaders reach the brick and gradient pools'
        // buffers through them (glsl/include/volume.glsl).
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default().buffer_device_address(true);
        let dinfo = vk::DeviceCreateInfo::default()
            .queue_create_infos(&qinfo)
            .enabled_features(&base)
            .push_next(&mut f13)
            .push_next(&mut f12);
        let device = match instance.create_device(physical, &dinfo, None) {
            Ok(d) => d,
            Err(e) => {
                destroy_messenger(&debug_instance);
                return Err(vk_err("creating the logical device")(e));
            }
        };
        let queue = device.get_device_queue(queue_family, 0);
        let debug_device =
            has_debug_utils.then(|| ash::ext::debug_utils::Device::new(&instance, &device));
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device: physical,
            debug_settings: {
                let mut d = gpu_allocator::AllocatorDebugSettings::default();
                d.log_leaks_on_shutdown = true;
                d
            },
            buffer_device_address: true,
            allocation_sizes: Default::default(),
        })
        .map_err(|source| GpuError::Alloc {
            what: "the allocator".into(),
            error: source,
        })?;
        let pool = device
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(queue_family)
                    .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                None,
            )
            .map_err(vk_err("creating the command pool"))?;
        let pipelines = match super::pipeline_store::PipelineStore::new(
            &device,
            &properties,
            super::pipeline_store::cache_dir(opts.pipeline_cache.as_deref()),
        ) {
            Ok(p) => p,
            Err(e) => {
                device.destroy_command_pool(pool, None);
                drop(allocator);
                device.destroy_device(None);
                destroy_messenger(&debug_instance);
                return Err(vk_err("creating the pipeline cache")(e));
            }
        };
        let gpu = Gpu(Arc::new(GpuShared {
            _entry: entry,
            instance,
            debug_instance,
            messenger,
            debug_device,
            physical,
            device,
            queue,
            queue_family,
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            is_cpu: properties.device_type == vk::PhysicalDeviceType::CPU,
            properties,
            device_name: names[chosen].clone(),
            timestamp_valid_bits,
            fragment_stores,
            counters,
            validation: opts.validate,
            command_pool: Mutex::new(pool),
            submits: Default::default(),
            pipelines: ManuallyDrop::new(pipelines),
        }));
        gpu.set_name(pool, "command_pool");
        Ok(gpu)
    }

    /// Gives a Vulkan object a debug name, so validation messages name it.
    pub fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        if let Some(dd) = &self.debug_device {
            if let Ok(c) = CString::new(name) {
                let info = vk::DebugUtilsObjectNameInfoEXT::default()
                    .object_handle(handle)
                    .object_name(&c);
                unsafe {
                    let _ = dd.set_debug_utils_object_name(&info);
                }
            }
        }
    }

    /// A snapshot of validation message counts.
    pub fn validation_report(&self) -> ValidationReport {
        let c = &self.counters;
        ValidationReport {
            enabled: self.validation,
            errors: c.errors.load(Ordering::SeqCst),
            warnings: c.warnings.load(Ordering::SeqCst),
            performance_warnings: c.performance_warnings.load(Ordering::SeqCst),
            messages: c.messages.lock().map(|m| m.clone()).unwrap_or_default(),
        }
    }

    /// Forgets the validation messages so far: a context shared by tests
    /// one after another reports each test's own (`validation_report`).
    pub fn reset_validation_report(&self) {
        let c = &self.counters;
        c.errors.store(0, Ordering::SeqCst);
        c.warnings.store(0, Ordering::SeqCst);
        c.performance_warnings.store(0, Ordering::SeqCst);
        if let Ok(mut m) = c.messages.lock() {
            m.clear();
        }
    }

    /// Writes the driver's pipeline cache to its file now (it is also
    /// written when the context goes).
    pub fn save_pipeline_cache(&self) {
        self.pipelines.save(&self.device);
    }

    /// Live gpu-allocator allocations (name, bytes): empty once every
    /// resource is dropped — the tests' leak check.
    pub fn live_allocations(&self) -> Vec<(String, u64)> {
        let rep = self.allocator.lock().unwrap().generate_report();
        rep.allocations
            .into_iter()
            .map(|a| (a.name, a.size))
            .collect()
    }

    pub fn validation_enabled(&self) -> bool {
        self.validation
    }

    pub fn limits(&self) -> &vk::PhysicalDeviceLimits {
        &self.properties.limits
    }

    /// Records commands with `record`, submits them, waits for completion and
    /// returns the wall time from submit to fence. `pass` names the work for
    /// error messages (device loss, out of memory). Waits first for every
    /// submission in flight (`submit_async`), so what this writes is never
    /// read by a frame still running.
    pub fn submit<F>(&self, pass: &str, record: F) -> GpuResult<Duration>
    where
        F: FnOnce(vk::CommandBuffer),
    {
        self.wait_all()?;
        let ticket = self.submit_async(pass, record)?;
        self.wait(ticket)
    }
}

impl Drop for GpuShared {
    fn drop(&mut self) {
        unsafe {
            let _ = self.device.device_wait_idle();
            self.drain_deferred();
            let device = self.device.clone();
            self.pipelines.destroy(&device);
            ManuallyDrop::drop(&mut self.pipelines);
            let pool = *self.command_pool.lock().unwrap();
            self.device.destroy_command_pool(pool, None);
            // The allocator must go before the device. Report leaks ourselves:
            // gpu-allocator logs them through `log`, which has no sink here.
            if let Ok(a) = self.allocator.lock() {
                for l in a.generate_report().allocations {
                    eprintln!(
                        "rtvg: leaked GPU allocation '{}' ({} bytes)",
                        l.name, l.size
                    );
                }
            }
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            if let Some(di) = &self.debug_instance {
                if self.messenger != vk::DebugUtilsMessengerEXT::null() {
                    di.destroy_debug_utils_messenger(self.messenger, None);
                }
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// Timestamp queries around passes. On lavapipe timestamps around compute
/// dispatches read near zero once a draw has run, so callers also time passes
/// by wall clock (see `Gpu::submit`); on real GPUs these are the pass times.
pub struct Timestamps {
    gpu: Gpu,
    pool: vk::QueryPool,
    count: u32,
    pub labels: Vec<String>,
}

impl Timestamps {
    pub fn new(gpu: &Gpu, max_passes: u32) -> GpuResult<Self> {
        let count = max_passes.max(1) * 2;
        let pool = unsafe {
            gpu.device
                .create_query_pool(
                    &vk::QueryPoolCreateInfo::default()
                        .query_type(vk::QueryType::TIMESTAMP)
                        .query_count(count),
                    None,
                )
                .map_err(vk_err("creating the timestamp query pool"))?
        };
        gpu.set_name(pool, "timestamp_queries");
        Ok(Self {
            gpu: gpu.clone(),
            pool,
            count,
            labels: Vec::new(),
        })
    }

    /// Room for at least `passes` timed passes (the pool is recreated when
    /// it is smaller; call outside any recording).
    pub fn ensure(&mut self, passes: u32) -> GpuResult<()> {
        if passes * 2 <= self.count {
            return Ok(());
        }
        let bigger = Timestamps::new(&self.gpu, passes.max(1))?;
        *self = bigger;
        Ok(())
    }

    /// Timestamp pairs the pool holds.
    pub fn capacity(&self) -> u32 {
        self.count / 2
    }

    pub fn supported(&self) -> bool {
        self.gpu.timestamp_valid_bits > 0
            && self.gpu.properties.limits.timestamp_compute_and_graphics == vk::TRUE
    }

    /// Resets all queries; record before the first pass.
    pub fn reset(&mut self, cmd: vk::CommandBuffer) {
        self.labels.clear();
        unsafe {
            self.gpu
                .device
                .cmd_reset_query_pool(cmd, self.pool, 0, self.count)
        };
    }

    /// Writes the start (`end == false`) or end timestamp of pass `label`.
    pub fn write(&mut self, cmd: vk::CommandBuffer, label: &str, end: bool) {
        if !self.supported() {
            return;
        }
        let idx = if end {
            (self.labels.len() as u32 - 1) * 2 + 1
        } else {
            self.labels.push(label.to_string());
            (self.labels.len() as u32 - 1) * 2
        };
        if idx >= self.count {
            return;
        }
        let stage = if end {
            vk::PipelineStageFlags2::ALL_COMMANDS
        } else {
            vk::PipelineStageFlags2::TOP_OF_PIPE
        };
        unsafe {
            self.gpu
                .device
                .cmd_write_timestamp2(cmd, stage, self.pool, idx)
        };
    }

    /// Per-pass GPU milliseconds, after the submission completed.
    pub fn read_ms(&self) -> Vec<(String, f64)> {
        if !self.supported() || self.labels.is_empty() {
            return Vec::new();
        }
        // Passes past the pool's size were not timed (`ensure` sizes it).
        let n = (self.labels.len() * 2).min(self.count as usize);
        let mut data = vec![0u64; n];
        let ok = unsafe {
            self.gpu.device.get_query_pool_results(
                self.pool,
                0,
                &mut data,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        };
        if ok.is_err() {
            return Vec::new();
        }
        let period = self.gpu.properties.limits.timestamp_period as f64;
        let mask = if self.gpu.timestamp_valid_bits >= 64 {
            u64::MAX
        } else {
            (1u64 << self.gpu.timestamp_valid_bits) - 1
        };
        self.labels
            .iter()
            .take(n / 2)
            .enumerate()
            .map(|(i, l)| {
                let dt = (data[2 * i + 1] & mask).wrapping_sub(data[2 * i] & mask) & mask;
                (l.clone(), dt as f64 * period * 1e-6)
            })
            .collect()
    }
}

impl Drop for Timestamps {
    fn drop(&mut self) {
        unsafe { self.gpu.device.destroy_query_pool(self.pool, None) };
    }
}

/// Occlusion queries: one per drawn object, counting the samples that pass
/// the depth test (exact on lavapipe; non-precise queries suffice for
/// visible / hidden).
pub struct OcclusionQueries {
    gpu: Gpu,
    pool: vk::QueryPool,
    pub count: u32,
}

impl OcclusionQueries {
    pub fn new(gpu: &Gpu, count: u32) -> GpuResult<Self> {
        let count = count.max(1);
        let pool = unsafe {
            gpu.device
                .create_query_pool(
                    &vk::QueryPoolCreateInfo::default()
                        .query_type(vk::QueryType::OCCLUSION)
                        .query_count(count),
                    None,
                )
                .map_err(vk_err("creating the occlusion query pool"))?
        };
        gpu.set_name(pool, "occlusion_queries");
        Ok(Self {
            gpu: gpu.clone(),
            pool,
            count,
        })
    }

    pub fn reset(&self, cmd: vk::CommandBuffer) {
        unsafe {
            self.gpu
                .device
                .cmd_reset_query_pool(cmd, self.pool, 0, self.count)
        };
    }

    pub fn begin(&self, cmd: vk::CommandBuffer, i: u32) {
        unsafe {
            self.gpu
                .device
                .cmd_begin_query(cmd, self.pool, i, vk::QueryControlFlags::empty())
        };
    }

    pub fn end(&self, cmd: vk::CommandBuffer, i: u32) {
        unsafe { self.gpu.device.cmd_end_query(cmd, self.pool, i) };
    }

    /// Passed samples of the first `n` queries, after the submission completed.
    pub fn read(&self, n: u32) -> GpuResult<Vec<u64>> {
        let mut data = vec![0u64; n.min(self.count) as usize];
        if data.is_empty() {
            return Ok(data);
        }
        unsafe {
            self.gpu
                .device
                .get_query_pool_results(
                    self.pool,
                    0,
                    &mut data,
                    vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                )
                .map_err(vk_err("reading occlusion queries"))?;
        }
        Ok(data)
    }
}

impl Drop for OcclusionQueries {
    fn drop(&mut self) {
        unsafe { self.gpu.device.destroy_query_pool(self.pool, None) };
    }
}
