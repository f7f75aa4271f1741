//! The scene-key reference: every key of every table of a scene file,
//! annotated, as one TOML example (`ANNOTATED`). `docs/scene-keys.md` is
//! generated from it (`reference_markdown`); the tests check that it names
//! exactly the keys each table accepts (serde's own field list of each
//! table's struct, so a key added to a table and not here fails) and that
//! the page is current (`RTVG_BLESS=1 cargo test --release --lib
//! scene_key_reference` rewrites it).

/// Every key, by table, with its default or an example and what it does.
/// Commented-out keys are optional without a default written here.
pub const ANNOTATED: &str = r#"[volume]                  # exactly one of `file`, `files` or `generate`
file = "bonsai.nrrd"      # .nrrd/.nhdr, .mhd/.mha, .nii/.nii.gz, DICOM (a folder or a file), or raw (+ FILE.json, or dims/dtype below)
# files = ["IM1", "IM2"]  # instead of `file`: a DICOM series as a list of slices (any order)
# orientation = "anatomical"  # NIfTI/DICOM/NRRD: reorder the voxels into RAS+ (default), or "storage"
# sdf = true              # the voxels are a signed distance field: blend = "iso" sphere-traces it
# generate = { kind = "marschner-lobb" }   # sphere {radius}, torus {major, minor},
#                                          # shell {radius, thickness}, marschner-lobb, slab {density}, shepp-logan
# dims = [128, 128, 128]  # generated grid (default 128³), or a headerless raw file's dims
# dtype = "u8"            # headerless raw: u8 | u16 | i16 | f32
# endian = "little"       # headerless raw: little | big
# offset = 0              # headerless raw: bytes before the voxels
# spacing = [1, 1, 1]     # overrides the file's spacing (world units per voxel, along the shown x, y, z)
# virtual = true          # generated only: voxels never stored, bricks evaluated on upload (e.g. 2048³)
slope = 1.0               # data value = slope * stored + intercept (e.g. DICOM rescale to HU)
intercept = 0.0

[transfer_function]       # one of `preset`, `points` or `file`; default: "auto" (below)
preset = "ct-bone"        # auto, ct-bone, ct-soft-tissue, ct-lung, ct-skin (HU; on data with no air near -1000 a note suggests the intercept), grayscale, hot, sdf-shell
# points = [[value, r, g, b, opacity], ...]   # data values; window coordinates in [0,1] with window/level
# window = 2000.0         # with level: points/presets span [level - window/2, level + window/2]
# level = 800.0
# file = "map.json"       # ParaView colour-map JSON (RGBPoints, optional Points); `name` picks one
# name = "Cool to Warm"
# opacity = 0.5           # ParaView maps without "Points": opacity ramp 0 -> this

[camera]                  # orbit (default) or look-at when `eye` is given; without target/distance/eye
                          # the orbit centres on and fits the bricks the TF makes active (`rtvg scene` prints that box)
azimuth = 30.0            # degrees about +z from +x
elevation = 20.0          # degrees above the xy plane
# distance = 400.0        # world units from the target; default: fits the active bricks
# target = [0, 0, 0]
# eye = [0, -300, 0]      # look-at mode
# up = [0, 0, 1]
fov = 30.0                # vertical, degrees
# near = 0.4              # default: distance / 1000
# far = 4000.0           # rays and meshes end at this distance along the view (default: beyond the volume)

[light]                   # Blinn-Phong; omit `direction` for a headlight
# direction = [1, 1, 1]   # toward the light (world)
intensity = 1.0
ambient = 0.25
diffuse = 0.7
specular = 0.3
shininess = 32.0

[render]
width = 512
height = 512
step = 0.5                # sample distance in voxels of the smallest spacing
blend = "dvr"             # dvr (emission-absorption) | mip (maximum intensity projection) | iso (first isosurface hit) | hybrid (isosurfaces + DVR behind them)
shading = true            # central-difference gradients + Blinn-Phong
preintegrated = false     # pre-integrated TF table: equal error at larger steps
jitter = true             # interleaved-sampling ray start offsets against wood-grain artifacts
early_termination = 0.99  # stop a ray at this accumulated alpha
background = [0, 0, 0, 1] # linear RGBA
exposure = 1.0
tonemap = "clamp"         # clamp | reinhard | aces
# opacity_unit = 1.0      # world length the TF opacities refer to (default: smallest spacing)
# raycast_stage = "fragment"  # fragment | compute: the shader stage running the ray caster
# gradients = "precomputed"   # precomputed (gradient pool, 4 B/voxel of the budget) | on-the-fly
# lod_bias = 0.0              # out of core: levels finer (<0) or coarser (>0) than one voxel per pixel
# iso_value = 0.5             # blend = "iso": the isosurface's data value (after slope/intercept)
# iso_refine = 10             # bisection steps refining each isosurface hit (0..=40)
# iso_min_step = 0.125        # iso/hybrid: adaptive sampling between samples down to this length (voxels; 0: point sampling only)
# iso_shading = "march"       # blend = "iso": march (shaded in the ray caster) | deferred (intersection, tri-cubic curvature, shading passes)
# iso_reconstruction = "catmull-rom"  # iso/hybrid: hits on the tri-cubic Catmull-Rom interpolant's level set (2-voxel apron) | trilinear

[[mesh]]                  # opaque triangle meshes, any number (none: no geometry pass exists)
file = "probe.obj"        # .obj (tobj), .ply (ASCII or binary, ply-rs-bw), .gltf/.glb (gltf); relative to the scene; or:
# shape = "cube"          # cube (edge 1) | sphere (diameter 1) | cylinder (diameter 1, height 1, along z)
# segments = 48           # sphere / cylinder tessellation
translate = [0, 0, 0]     # world units (the volume is centred on the origin)
rotate = [0, 0, 0]        # degrees about x, then y, then z
scale = 1.0               # or [sx, sy, sz]
# matrix = [[1,0,0,0], [0,1,0,0], [0,0,1,0], [0,0,0,1]]  # row-major mesh -> world, instead of the three above
color = [0.8, 0.8, 0.8]   # linear RGB
# ambient = 0.25         # Blinn-Phong coefficients (lit by [light]); each defaults to [light]'s
# diffuse = 0.7
# specular = 0.3
# shininess = 32.0

[[clip_plane]]            # up to 6; each keeps the half-space its normal points into
point = [0, -20, 0]       # world
normal = [0.3, 1, 0]

[crop]                    # axis-aligned crop box, world coordinates
min = [-100, -100, -50]
max = [100, 100, 50]

[[isosurface]]            # blend = "hybrid": 1 to 4 surfaces (none: an error naming [render] blend)
value = 500.0             # data value (after slope/intercept)
opacity = 0.3             # per crossing, in [0, 1] (default 1)
# color = [1, 0.9, 0.8]   # linear RGB (default: the TF's colour at value)

[style]                   # deferred isosurface styles (blend = "iso"; implies iso_shading = "deferred"), or DVR/hybrid styles below
curvature_map = "mean"    # k1 | k2 | mean | gaussian | curvedness | shape-index: colour by this measure
# curvature_range = [-0.01, 0.01]  # per world unit (default: +-1/4 per voxel; squared for gaussian; [-1, 1] shape-index)
# curvature_colormap = "coolwarm"  # coolwarm | grayscale | hot | a ParaView .json (relative to the scene)
# curvature_tf = "ridges-valleys"  # 2D TF over (k1, k2): ridges | valleys | ridges-valleys | an image (.png; x: k1, y: k2 from the bottom)
# curvature_tf_regions = [ { k1 = [0.05, 1], k2 = [-1, 1], color = [0.1, 0.1, 0.1], opacity = 1 } ]  # or paint (k1, k2) rectangles (per world unit; later ones win)
# curvature_tf_range = 0.02 # K: the 2D TF spans [-K, K]^2 per world unit (default 1/4 per voxel)
# sphere_map = "clay"      # lit sphere map replacing the lighting: clay | metal | toon | a square image (.png); also DVR and hybrid
tone = true               # Gooch warm-cool tone shading instead of Blinn-Phong
# tone_warm = [0.4, 0.4, 0.0]  # Gooch tone shading: the warm and cool colours and their
# tone_cool = [0.0, 0.0, 0.4]  # blends with the surface colour
# tone_alpha = 0.2
# tone_beta = 0.6
contours = "kindlmann"    # none | kindlmann (constant thickness in pixels) | plain (|n.v| <= threshold)
# contour_thickness = 1.5 # pixels (kindlmann, style_contours)
# contour_threshold = 0.25 # |n.v| (plain)
# contour_color = [0, 0, 0]
# curvature_flow = "k1"   # noise advected along the k1 | k2 principal direction in screen space
# flow_blend = 0.1        # the noise's weight per iteration (converges in ln(1/1024) / ln(1 - a) iterations)
# flow_length = 3.0       # advection length, pixels (taps at most a pixel apart)
# flow_contrast = 4.0     # the texture multiplies the colour by 2 clamp(1/2 + contrast (F - 1/2), 0, 1)
# flow_iterations = 8     # per frame (even; the history persists across frames of one view)

# DVR and hybrid styles (blend = "dvr" | "hybrid"): colours from lit sphere maps
# style_tf = [ { value = 120, style = "toon" }, { value = 200, style = "metal" } ]  # nodes: data value, style (clay | metal | toon | .png)
# style_gradient = 2.5    # data units per voxel from which the lookup uses the full normal (default 1 % of the TF's domain)
# style_contours = true   # push the lookup to the rim at silhouettes, contour_thickness pixels

[scattering]              # volume illumination of DVR samples (replaces Blinn-Phong; see [Volume illumination](illumination.md))
# phase = "hg"            # isotropic (default) | hg | two-term-hg | cornette-shanks
# g = 0.3                 # mean cosine (> 0 forward); two-term-hg: g (0.8), g2 (-0.3), weight (0.8)
# g2 = -0.3              # two-term-hg: the second lobe's mean cosine
# weight = 0.8           # two-term-hg: the first lobe's weight
# albedo = [1, 1, 1]      # times the TF colour: the single-scattering albedo per RGB channel
# emission = 0.0          # emitted radiance per unit TF colour (1 with no lights: emission-absorption)
# ambient = 0.0           # isotropic, unshadowed ambient radiance
# shadows = "volume"      # volume (shadow volume over the active bricks) | half-angle (slicing; one directional light) | deep (deep shadow maps; also lights blend = "iso" and "hybrid", and meshes) | none
# shadow_cell = 2         # shadow-volume lattice spacing (voxels, power of two <= the brick)
# shadow_step = 0.5       # shadow-ray step (voxels; volume and deep)
# dsm_epsilon = 0.01      # deep: the bound on each light sample's transmittance (1e-5..0.5)
# dsm_resolution = 512    # deep: texels per map side (per cube face for a point light), a multiple of dsm_tile
# dsm_tile = 16           # deep: tile edge in texels (8, 16, 32); one node brick = one tile x one layer of 4 nodes
# dsm_budget_mib = 256    # deep: node-brick budget (--dsm-budget); too small: rebuilt with epsilon doubled, reported
# light_texel = 1.0       # half-angle light buffer texel (voxels)
# multiple_scattering = false  # half-angle or deep: the multiple-scattering approximation (cone-blurred, chromatically attenuated indirect light)
# indirect_cone = 15      # its cone half-angle (degrees)
# surface_range = [50, 95]  # data values shaded by Blinn-Phong with [light] instead (e.g. "surface shading on the leaves only")

[[light_source]]          # up to 4; any implies [scattering] with its defaults
direction = [1, 0, 1]     # a directional light, toward it (world); or instead:
# position = [0, 0, 200]  # a point light (world), 1/r^2 falloff
intensity = [4, 4, 4]     # HDR RGB (or one number): irradiance, or radiant intensity per steradian
"#;

/// docs/scene-keys.md.
pub fn reference_markdown() -> String {
    format!(
        "[README](../README.md) · [all pages](README.md)\n\n\
         # Scene-key reference\n\n\
         Generated from the code (`rtvg::scene::keys::ANNOTATED`, checked \
         against the keys each table accepts); `RTVG_BLESS=1 cargo test \
         --release --lib scene_key_reference` rewrites it, and the same test \
         fails when it drifts. Every table rejects unknown keys, naming the \
         key and its line; bad values are errors naming the key and its \
         line. Paths are relative to the scene file. What the keys do in \
         depth: [using.md](using.md) and the technique pages.\n\n\
         ```toml\n{ANNOTATED}```\n"
    )
}

/// The keys `ANNOTATED` names per table (`[t]` or `[[t]]` headers; lines
/// `key = ...` or `# key = ...`).
pub fn annotated_keys() -> Vec<(String, Vec<String>)> {
    let mut tables: Vec<(String, Vec<String>)> = Vec::new();
    for line in ANNOTATED.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            let name = l.split(']').next().unwrap_or("").trim_start_matches('[');
            tables.push((name.to_string(), Vec::new()));
            continue;
        }
        let l = l.trim_start_matches('#').trim_start();
        let Some((key, _)) = l.split_once('=') else {
            continue;
        };
        let key = key.trim();
        let is_key = !key.is_empty()
            && key
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if let (true, Some(t)) = (is_key, tables.last_mut()) {
            if !t.1.iter().any(|k| k == key) {
                t.1.push(key.to_string());
            }
        }
    }
    tables
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::de::{self, Deserialize, Visitor};

    /// A deserializer that only records the field list serde passes to
    /// `deserialize_struct`: the keys a table accepts (renames included).
    struct FieldNames(Option<&'static [&'static str]>);

    impl<'de> de::Deserializer<'de> for &mut FieldNames {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(de::Error::custom("field names only"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            self.0 = Some(fields);
            Err(de::Error::custom("field names only"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
            bytes byte_buf option unit unit_struct newtype_struct seq tuple
            tuple_struct map enum identifier ignored_any
        }
    }

    fn fields_of<'de, T: Deserialize<'de>>() -> Vec<String> {
        let mut d = FieldNames(None);
        let _ = T::deserialize(&mut d);
        d.0.expect("a struct")
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    #[test]
    fn scene_key_reference_names_every_key_of_every_table() {
        use crate::scene::*;
        let tables: Vec<(&str, Vec<String>)> = vec![
            ("volume", fields_of::<VolumeSection>()),
            ("transfer_function", fields_of::<TfSection>()),
            ("camera", fields_of::<CameraSection>()),
            ("light", fields_of::<LightSection>()),
            ("render", fields_of::<RenderSection>()),
            ("mesh", fields_of::<MeshSection>()),
            ("clip_plane", fields_of::<ClipPlaneSection>()),
            ("crop", fields_of::<CropSection>()),
            ("isosurface", fields_of::<IsosurfaceSection>()),
            ("style", fields_of::<style::StyleSection>()),
            ("scattering", fields_of::<scatter::ScatteringSection>()),
            ("light_source", fields_of::<scatter::LightSourceSection>()),
        ];
        let top = fields_of::<SceneFile>();
        let annotated = annotated_keys();
        let names: Vec<&str> = annotated.iter().map(|(t, _)| t.as_str()).collect();
        assert_eq!(
            names,
            top.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            "the reference's tables (in order) against the scene file's"
        );
        for (table, accepted) in &tables {
            let (_, named) = annotated
                .iter()
                .find(|(t, _)| t == table)
                .unwrap_or_else(|| panic!("[{table}] is not in the reference"));
            let mut a = accepted.clone();
            let mut n = named.clone();
            a.sort();
            n.sort();
            assert_eq!(
                n, a,
                "[{table}]: the reference's keys against the keys the table accepts"
            );
        }
    }

    /// docs/scene-keys.md is what the code says (`RTVG_BLESS=1` rewrites it).
    #[test]
    fn scene_key_reference_is_current() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/scene-keys.md");
        let want = reference_markdown();
        if std::env::var_os("RTVG_BLESS").is_some() {
            std::fs::write(&path, &want).unwrap();
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "docs/scene-keys.md differs from rtvg::scene::keys: run \
             `RTVG_BLESS=1 cargo test --release --lib scene_key_reference` and commit it"
        );
    }
}
