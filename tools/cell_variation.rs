//! How much a TF-adaptive step could save on a scene: the share of occupied
//! skipping cells (8^3 voxels plus a one-voxel border, as the ray caster
//! classifies them) whose classified variation is small.
//!
//! In a cell whose TF-classified extinction sigma (per world unit, from the
//! TF opacity per opacity unit) stays within [s_min, s_max] and colour
//! within a range of width dc, any sampling of a ray's chord L through the
//! cell (one sample or many, opacity corrected exactly for its segment)
//! differs from the exact integral by at most L (s_max - s_min) in optical
//! depth plus dc min(1, s_max L) in emitted colour: a step adapted to the
//! content could grow without bound there, at that error. This tool prints
//! the share of occupied cells whose bound (with L the cell's diagonal) is
//! below each threshold.
//!
//! Usage: cargo run --release --example cell_variation -- SCENE.toml [...]
fn main() -> anyhow::Result<()> {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        anyhow::bail!("usage: cell_variation SCENE.toml [SCENE.toml ...]");
    }
    for path in &paths {
        probe(path)?;
    }
    Ok(())
}

fn probe(path: &str) -> anyhow::Result<()> {
    let sc = rtvg::scene::Scene::load(path.as_ref())?;
    if sc.volume.is_virtual() {
        // Its voxels are evaluated brick by brick on upload, never stored.
        println!("{path}: skipped: a virtual generated volume has no stored voxels to classify");
        return Ok(());
    }
    let p = rtvg::volume::brick::Pyramid::build(&sc.volume, 32, 1);
    let unit = sc.settings.unit(&sc.volume);
    let sp = sc.volume.spacing;
    let l = 8.0 * (sp[0] * sp[0] + sp[1] * sp[1] + sp[2] * sp[2]).sqrt();
    let vm = sc.value_map;
    let tf = &sc.tf;
    let sig = |a: f64| -(1.0 - a.min(rtvg::tf::MAX_OPACITY)).ln() / unit;
    let th = [1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 3e-1];
    let mut cnt = [0usize; 6];
    let mut occ = 0usize;
    for &(mn, mx) in &p.cell_min_max {
        let (a, b) = (vm.slope * mn + vm.intercept, vm.slope * mx + vm.intercept);
        let (a, b) = (a.min(b), a.max(b));
        let mut vals = vec![a, b];
        for q in &tf.points {
            if q.value > a && q.value < b {
                vals.push(q.value);
            }
        }
        let ev: Vec<([f64; 3], f64)> = vals.iter().map(|&v| tf.eval(v)).collect();
        let amax = ev.iter().map(|e| e.1).fold(0.0, f64::max);
        if amax <= 0.0 {
            continue;
        }
        occ += 1;
        let smax = ev.iter().map(|e| sig(e.1)).fold(0.0, f64::max);
        let smin = ev.iter().map(|e| sig(e.1)).fold(f64::MAX, f64::min);
        let mut dc = 0.0f64;
        for k in 0..3 {
            let cmax = ev.iter().map(|e| e.0[k]).fold(f64::MIN, f64::max);
            let cmin = ev.iter().map(|e| e.0[k]).fold(f64::MAX, f64::min);
            dc = dc.max(cmax - cmin);
        }
        let err = l * (smax - smin) + dc * (smax * l).min(1.0);
        for (i, t) in th.iter().enumerate() {
            if err <= *t {
                cnt[i] += 1;
            }
        }
    }
    print!(
        "{path}: {} cells, {occ} occupied; bound <=",
        p.cell_min_max.len()
    );
    for (i, t) in th.iter().enumerate() {
        print!(" {t}: {:.1}%", 100.0 * cnt[i] as f64 / occ.max(1) as f64);
    }
    println!();
    Ok(())
}
