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
}

pub fn run(args: InfoArgs) -> Result<()> {
    let InfoArgs {
        volume,
        dims,
        dtype,
        spacing,
    } = args;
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
    let v = Volume::open(&volume, raw.as_ref())?;
    pb.finish_and_clear();
    println!("{}", volume.display());
    println!(
        "  dims      {} x {} x {} ({} voxels)",
        v.dims[0],
        v.dims[1],
        v.dims[2],
        v.voxel_count()
    );
    println!(
        "  type      {} ({} MiB)",
        v.dtype(),
        (v.voxel_count() * v.dtype().size()) >> 20
    );
    println!(
        "  spacing   {} x {} x {}",
        v.spacing[0], v.spacing[1], v.spacing[2]
    );
    let e = v.extent();
    println!(
        "  extent    {:.3} x {:.3} x {:.3} (world units)",
        e.x, e.y, e.z
    );
    println!("  range     {} .. {}", v.range.0, v.range.1);
    let h = v.histogram(16)?;
    let n = v.voxel_count() as f64;
    let w = (v.range.1 - v.range.0) / 16.0;
    println!("  histogram (16 bins):");
    for (i, c) in h.iter().enumerate() {
        let lo = v.range.0 + w * i as f64;
        let bar = "#".repeat(((*c as f64 / n) * 200.0).ceil().min(50.0) as usize);
        println!(
            "    {:>12.2} .. {:>12.2} {:>6.2}% {bar}",
            lo,
            lo + w,
            100.0 * *c as f64 / n
        );
    }
    Ok(())
}
