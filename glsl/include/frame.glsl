// Per-frame parameters shared by every pass (std140). Mirrored member by
// member by `FrameUniforms` in src/render/uniforms.rs; a test compares the
// names and offsets compiled here with the Rust struct.
layout(std140, set = 0, binding = 0) uniform Frame {
    mat4 view_proj;      // world -> Vulkan clip space
    mat4 inv_view_proj;  // clip -> world
    vec4 eye;            // xyz: camera position (world; rays start from ray_anchor instead); w: near distance
    vec4 box_min;        // xyz: world min corner of the volume box
    vec4 box_max;        // xyz: world max corner
    vec4 spacing;        // xyz: voxel spacing (world); w: zero-gradient threshold (uploaded units per smallest spacing)
    ivec4 dims;          // xyz: voxel dims; w: TF table size
    vec4 tf_map;         // TF table coordinate in [0, 1] of an uploaded value v: x v + y (value map, TF domain, value_scale folded)
    vec4 march;          // x: step h (world), y: opacity unit (world), z: early-termination alpha, w: max steps
    vec4 light_dir;      // xyz: unit vector toward the light (world); w: intensity
    vec4 light_k;        // x: ambient, y: diffuse, z: specular, w: shininess
    vec4 background;     // rgba, linear
    vec4 post;           // x: exposure, y: tone-map operator, z: pre-integration table size, w: frame index
    uvec4 size;          // x: width, y: height
    ivec4 bricks;        // xyz: virtual bricks per axis (finest level); w: brick payload edge B (voxels)
    ivec4 slots;         // x: apron A; y: slot edge S = B + 2A; z: S^3; w: slots per pool buffer
    vec4 cam_right;      // xyz: camera right * tan(fov/2) * aspect; w: the camera's far distance (rays and meshes end there; view_proj's far plane lies beyond the volume box)
    vec4 cam_up;         // xyz: camera up * tan(fov/2)
    vec4 cam_forward;    // xyz: unit view direction; w: near distance
    ivec4 cells;         // xyz: empty-space-skipping cells per axis; w: cell edge (voxels)
    vec4 lod;            // x: pixel footprint per unit distance (2 tan(fov/2) / height); y: level bias; z: coarsest level; w: smallest spacing
    // Clip state (src/model/clip.rs): planes keep dot(n, p) + w >= 0.
    ivec4 clip_info;     // x: number of clip planes; y: crop box on
    vec4 clip_planes[6]; // xyz: unit normal; w: offset
    vec4 crop_min;       // xyz: crop box min (world); w: 1 if on
    vec4 crop_max;       // xyz: crop box max
    vec4 iso;            // x: isosurface value (uploaded units); y: refinement iterations; z: hybrid surfaces; w: adaptive sampling's shortest interval (world; 0: off)
    vec4 ray_anchor;     // xyz: the eye's foot on the anchor plane (through the volume centre, normal to the view); w: the plane's distance ahead of the eye (pixel_ray.glsl)
    vec4 face_order;     // x: 0.25 / R, R bounding |t| of the volume box on every pixel ray (pixel_ray.glsl face_depth)
    // Hybrid ray casting (raycast.glsl, BLEND 3): iso.z surfaces.
    vec4 hybrid_values;  // per surface: value (uploaded units)
    vec4 hybrid_opacity; // per surface: opacity of a crossing
    vec4 hybrid_colors[4]; // per surface: rgb, linear
    vec4 sdf;            // sphere tracing (raycast.glsl sdf_trace): x: bound on adjacent voxels' difference (uploaded units); y: 1 on
    vec4 iso_polish;     // x: Newton steps polishing isosurface hits onto the Catmull-Rom interpolant (raycast.glsl polish_hit; 0: off)
    // Deferred styles (illustrate.glsl, src/model/illustrate.rs).
    vec4 style;          // x: curvature measure (0: no map); y: contours (0 off, 1 Kindlmann, 2 plain); z: contour pixels / |n.v| threshold; w: tone shading on
    vec4 style_range;    // x, y: the measure's range; z: colour table entries; w: 1 unlit (shading off)
    vec4 contour_color;  // rgb, linear
    vec4 tone_warm;      // rgb: warm colour; w: beta (warm + beta c)
    vec4 tone_cool;      // rgb: cool colour; w: alpha (cool + alpha c)
    vec4 curvature_tf;   // x: 1 on; y: K (the table spans [-K, K]^2 over (k1, k2)); z, w: table width, height
    vec4 sphere_map;     // x: 1 on (a lit sphere map replaces the lighting); y: its edge in pixels
    // Curvature flow (glsl/deferred/flow.comp, src/model/illustrate.rs CurvatureFlow).
    vec4 flow;           // x: 0 off, 1 along the k1 direction, 2 along k2; y: noise blend a; z: advection length (pixels)
    vec4 flow_shade;     // x: contrast (the shading pass multiplies by 2 clamp(1/2 + x (F - 1/2), 0, 1))
    // Style TFs of DVR and hybrid frames (style.glsl, src/model/illustrate.rs StyleTf).
    vec4 style_tf;       // x: nodes (0: off); y: layer edge (pixels); z: gradient of a full-normal lookup (uploaded units per smallest spacing); w: style contour thickness (pixels; 0 off)
    // Volume illumination (scatter.glsl, src/model/scatter.rs).
    vec4 scatter;        // x: lights (0: off); y: shadows (0 none, 1 shadow volume); z: emission; w: ambient radiance
    vec4 scatter_albedo; // rgb: multiplies the TF colour into the albedo; w: phase function kind (phase.glsl)
    vec4 scatter_phase;  // xyz: the phase function's parameters
    vec4 light_pos[4];   // xyz: toward a directional light (unit) or a point light's position; w: 0 directional, 1 point
    vec4 light_rgb[4];   // rgb: HDR intensity (irradiance, or intensity per steradian)
    vec4 shadow;         // shadow volume: x: lattice spacing (voxels); y: points per brick edge; z: points per brick; w: slots per light
    vec4 shadow_march;   // x: shadow-ray step (world); y: most steps; z: TF table entries of the extinction table; w: lit isosurface's shadow offset (world)
    // Half-angle slicing (glsl/light/half_*.comp, src/render/halfangle.rs).
    vec4 half_angle;     // xyz: unit slice normal s (s . light travel > 0); w: slice spacing d (world)
    vec4 half_range;     // x: plane offset c of slice 0's front (dot(s, x)); y: slices; z: d along the light's travel (d / s.w_l); w: 1 on
    vec4 light_origin;   // xyz: the light buffer's corner (world); w: texel edge (world)
    vec4 light_u;        // xyz: unit axis of the buffer's x (perpendicular to the light's travel); w: width (texels)
    vec4 light_v;        // xyz: unit axis of its y; w: height (texels)
    vec4 half_lo;        // xyz: the active bricks' bounding box min (world)
    vec4 half_hi;        // xyz: its max
    vec4 scatter_surface; // surface shading on a TF range: x, y: its TF table coordinates in [0, 1]; z: 1 on
    vec4 half_ms;        // multiple-scattering approximation: x: 1 on; y: the indirect light's blur radius per slab (texels); z: forward fraction (1 + <mu>) / 2 of scattered light
};
