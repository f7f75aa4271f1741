//! `rtvg info`: Print a volume's dims, type, spacing, value range and histogram.

#[allow(unused_imports)]
use super::*;

#[derive(Args)]
pub struct InfoArgs {
    pub volume: PathBuf,
    /// Dims X,Y,Z of a headerless raw file.
    #[arg(long, value_delimiter = ',')]
    pub dims: Option<Vec<usize>>,
    /// Voxel type of a headerless raw file (u8, u16, i16, f32).
    #[arg(long)]
    pub dtype: Option<String>,
    /// Spacing X,Y,Z of a headerless raw file.
    #[arg(long, value_delimiter = ',')]
    pub spacing: Option<Vec<f64>>,
    /// Draw the histogram (log counts over data values, 256 bins) to this
    /// PNG; given a scene instead of a volume, its TF's opacity is drawn
    /// over it.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// The histogram as a PNG: log10(1 + count) over 256 bins of data values,
/// and a scene's TF opacity (scaled to the plot's height) over it.
/// `fine` (bins of the range, one per integer value when `exact`) regrouped
/// into `n` equal bins of [lo, hi], as `Volume::histogram(n)` would count
/// them: one scan of the volume serves every histogram `info` shows.
fn rebin(fine: &[u64], exact: bool, (lo, hi): (f64, f64), n: usize) -> Vec<u64> {
    let mut out = vec![0u64; n];
    let scale = if hi > lo { n as f64 / (hi - lo) } else { 0.0 };
    let fw = if exact {
        1.0
    } else {
        (hi - lo) / fine.len() as f64
    };
    for (i, &c) in fine.iter().enumerate() {
        // An exact bin is its value; a fine bin's centre lies in the bin
        // its voxels fall into when n divides the fine count.
        let v = if exact {
            i as f64
        } else {
            (i as f64 + 0.5) * fw
        };
        out[((v * scale) as usize).min(n - 1)] += c;
    }
    out
}

fn plot_histogram(
    v: &Volume,
    fine: &[u64],
    exact: bool,
    tf: Option<&(crate::tf::TransferFunction, crate::model::ValueMap)>,
    path: &Path,
) -> Result<()> {
    use crate::residency::plot::{plot_png, Panel};
    const BINS: usize = 256;
    let (lo, hi) = v.range;
    let h = rebin(fine, exact, v.range, BINS);
    let vm = tf.map_or(crate::model::ValueMap::default(), |t| t.1);
    let data = |s: f64| vm.slope * s + vm.intercept;
    let w = (hi - lo) / BINS as f64;
    let logs: Vec<f64> = h.iter().map(|&c| (1.0 + c as f64).log10()).collect();
    let top = logs.iter().cloned().fold(0.0, f64::max).max(1.0);
    let mut series = vec![("LOG10 COUNT", logs)];
    if let Some((t, _)) = tf {
        let op: Vec<f64> = (0..BINS)
            .map(|i| t.eval(data(lo + w * (i as f64 + 0.5))).1 * top)
            .collect();
        series.push(("TF OPACITY", op));
    }
    let title = format!("HISTOGRAM OF {}", v.name.to_uppercase());
    plot_png(
        path,
        &title,
        &[Panel {
            title: if tf.is_some() {
                "LOG10 VOXEL COUNT PER BIN. TF OPACITY: 1 AT THE TOP COUNT"
            } else {
                "LOG10 VOXEL COUNT PER BIN"
            },
            series,
            x: Some(("VALUE", data(lo + 0.5 * w), data(hi - 0.5 * w))),
        }],
    )
    .with_context(|| format!("{}: cannot write the plot", path.display()))?;
    outln!("wrote {}", path.display());
    Ok(())
}

/// A value with the digits it needs (integers as integers).
fn fmt_value(x: f64) -> String {
    if x == x.round() && x.abs() < 1e15 {
        format!("{x:.0}")
    } else if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) {
        format!("{x:.4e}")
    } else {
        format!("{x:.4}")
    }
}

pub fn run(args: InfoArgs) -> Result<()> {
    let InfoArgs {
        volume,
        dims,
        dtype,
        spacing,
        plot,
    } = args;
    if let Some(p) = &plot {
        crate::output::check_image_path(p)?;
        crate::output::check_output(p, &[volume.as_path()])?;
    }
    let raw = match (dims, dtype) {
        (Some(d), Some(t)) => {
            if d.len() != 3 {
                bail!("--dims needs three values X,Y,Z");
            }
            let dtype = DType::parse(&t)
                .with_context(|| format!("--dtype '{t}': use u8, u16, i16 or f32"))?;
            let sp = spacing.unwrap_or(vec![1.0; 3]);
            if sp.len() != 3 {
                bail!("--spacing needs three values");
            }
            Some(RawSpec {
                dims: [d[0], d[1], d[2]],
                dtype,
                spacing: [sp[0], sp[1], sp[2]],
                endian: "little".into(),
                offset: 0,
            })
        }
        (None, None) => None,
        _ => bail!("--dims and --dtype go together"),
    };
    let pb = spinner(&format!("reading {}", volume.display()));
    // A scene: its volume (as the scene reads it) and its TF for the plot.
    let (v, tf) = if is_scene_file(&volume) {
        let s = Scene::load(&volume)?;
        (s.volume, Some((s.tf, s.value_map)))
    } else {
        (Volume::open(&volume, raw.as_ref())?, None)
    };
    pb.finish_and_clear();
    for n in &v.notes {
        errln!("rtvg: note: {n}");
    }
    outln!("{}", volume.display());
    outln!(
        "  dims      {} x {} x {} ({} voxels)",
        v.dims[0],
        v.dims[1],
        v.dims[2],
        v.voxel_count()
    );
    outln!(
        "  type      {} ({} MiB)",
        v.dtype(),
        (v.voxel_count() * v.dtype().size()) >> 20
    );
    outln!(
        "  spacing   {} x {} x {}",
        v.spacing[0],
        v.spacing[1],
        v.spacing[2]
    );
    let e = v.extent();
    outln!(
        "  extent    {:.3} x {:.3} x {:.3} (world units)",
        e.x,
        e.y,
        e.z
    );
    outln!("  range     {} .. {}", v.range.0, v.range.1);
    if let Some((a, b)) = v.value_map {
        outln!(
            "  rescale   data = {a} * stored + {b} (the file's; data {} .. {})",
            fmt_value((a * v.range.0 + b).min(a * v.range.1 + b)),
            fmt_value((a * v.range.0 + b).max(a * v.range.1 + b))
        );
    }
    match &v.orientation {
        Some(o) => outln!("  orientation {}", o.describe()),
        None if v.path.as_deref().is_some_and(|p| {
            let l = p.to_string_lossy().to_ascii_lowercase();
            l.ends_with(".nii") || l.ends_with(".nii.gz") || p.is_dir()
        }) =>
        {
            outln!("  orientation none in the file: storage order (x = i, y = j, z = k)")
        }
        None => {}
    }
    // A fine histogram gives the percentiles and the background peak; the
    // printed one has 32 bins with log-scaled bars, so a structure holding
    // 0.1 % of the voxels is as visible as the background holding 99 %.
    // Integer data up to 65 536 distinct values: one bin per value, exact
    // percentiles; otherwise 4096 bins, interpolated within a bin.
    let (lo, hi) = v.range;
    let exact = v.dtype() != DType::F32 && hi - lo <= 65535.0;
    let fine_bins = if exact { (hi - lo) as usize + 1 } else { 4096 };
    let fine = v.histogram(fine_bins)?;
    let n = v.voxel_count() as f64;
    let fw = if exact {
        1.0
    } else {
        (hi - lo) / fine_bins as f64
    };
    let value_at = |q: f64| -> f64 {
        let target = q * n;
        let mut acc = 0f64;
        for (i, &c) in fine.iter().enumerate() {
            if acc + c as f64 >= target && c > 0 {
                if exact {
                    return lo + i as f64;
                }
                let f = ((target - acc) / c as f64).clamp(0.0, 1.0);
                return lo + fw * (i as f64 + f);
            }
            acc += c as f64;
        }
        hi
    };
    let qs = [0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99, 0.999];
    let pct: Vec<String> = qs
        .iter()
        .map(|&q| format!("{}% {}", q * 100.0, fmt_value(value_at(q))))
        .collect();
    outln!("  percentiles {}", pct.join(", "));
    let (peak, peak_count) = fine
        .iter()
        .enumerate()
        .max_by_key(|(_, &c)| c)
        .map(|(i, &c)| (lo + fw * (i as f64 + if exact { 0.0 } else { 0.5 }), c))
        .unwrap_or((lo, 0));
    if exact {
        outln!(
            "  peak      {} ({:.1}% of the voxels hold this value: usually the background)",
            fmt_value(peak),
            100.0 * peak_count as f64 / n
        );
    } else {
        outln!(
            "  peak      {} ({:.1}% of the voxels within {} of it: usually the background)",
            fmt_value(peak),
            100.0 * peak_count as f64 / n,
            fmt_value(0.5 * fw)
        );
    }
    const BINS: usize = 32;
    let h = rebin(&fine, exact, v.range, BINS);
    let w = (hi - lo) / BINS as f64;
    let top = h.iter().cloned().max().unwrap_or(1).max(1) as f64;
    outln!("  histogram ({BINS} bins; bar length grows with log(count)):");
    for (i, c) in h.iter().enumerate() {
        let b0 = lo + w * i as f64;
        let len = if *c == 0 {
            0
        } else {
            (1.0 + 40.0 * ((*c as f64).ln() / top.ln().max(1e-9)))
                .round()
                .clamp(1.0, 41.0) as usize
        };
        outln!(
            "    {:>12} .. {:>12} {:>8.4}% {}",
            fmt_value(b0),
            fmt_value(b0 + w),
            100.0 * *c as f64 / n,
            "#".repeat(len)
        );
    }
    if let Some(p) = &plot {
        plot_histogram(&v, &fine, exact, tf.as_ref(), p)?;
    }
    Ok(())
}
