//! The transfer function on the device: the 1D table (opacities corrected
//! for the step for DVR and hybrid frames), the pre-integrated table and
//! the style TF's node index and sphere-map layers
//! (`glsl/include/style.glsl`), each made only for frames that use it
//! (`FramePlan`) and rebuilt only when what it depends on changes
//! (`glsl/include/tf.glsl`). Every feature reads them from the board.

use super::f32_bytes;
use crate::gpu::{Buffer, Gpu, GpuResult};
use crate::tf::TransferFunction;
use ash::vk;

type TfKey = (
    TransferFunction,
    (f64, f64),
    usize,
    Option<(u64, u64)>,
    Option<Vec<(u64, usize)>>,
);
type PreintKey = (TransferFunction, (f64, f64), usize, u64, u64);

#[derive(Default)]
pub struct TfTables {
    tf: Option<(Buffer, usize)>,
    tf_key: Option<TfKey>,
    preint: Option<Buffer>,
    preint_key: Option<PreintKey>,
    /// Style TFs: the node-to-layer table and the layers
    /// (`glsl/include/style.glsl`), with what they were built from.
    styles: Option<(Buffer, Buffer, StyleKey)>,
}

type StyleKey = (Vec<usize>, Vec<String>, usize);

impl TfTables {
    pub fn tf(&self) -> Option<&Buffer> {
        self.tf.as_ref().map(|(b, _)| b)
    }

    pub fn preint(&self) -> Option<&Buffer> {
        self.preint.as_ref()
    }

    /// The style TF's node-to-layer table and layer array.
    pub fn styles(&self) -> Option<(&Buffer, &Buffer)> {
        self.styles.as_ref().map(|(a, b, _)| (a, b))
    }

    /// The style TF's tables for `style` (DVR and hybrid), or none.
    pub fn ensure_styles(
        &mut self,
        gpu: &Gpu,
        style: Option<&crate::model::illustrate::Style>,
    ) -> GpuResult<()> {
        let Some((nodes, layers)) = style.and_then(|s| s.volume_style_parts()) else {
            self.styles = None;
            return Ok(());
        };
        let key: StyleKey = (
            nodes.iter().map(|n| n.1).collect(),
            layers.iter().map(|l| l.source.clone()).collect(),
            layers[0].size,
        );
        if self.styles.as_ref().is_some_and(|s| s.2 == key) {
            return Ok(());
        }
        let index: Vec<f32> = nodes
            .iter()
            .flat_map(|n| [n.1 as f32, 0.0, 0.0, 0.0])
            .collect();
        let maps: Vec<f32> = layers
            .iter()
            .flat_map(|l| l.table.iter())
            .flat_map(|c| [c[0] as f32, c[1] as f32, c[2] as f32, 1.0])
            .collect();
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        self.styles = Some((
            Buffer::upload(gpu, "style_index", &f32_bytes(&index), usage)?,
            Buffer::upload(gpu, "style_maps", &f32_bytes(&maps), usage)?,
            key,
        ));
        Ok(())
    }

    /// The 1D TF table. For DVR the opacities are stored already corrected
    /// for the step (`corrected = Some((h, unit))`): no pow() per sample.
    /// Interpolating corrected opacities instead of correcting interpolated
    /// ones differs by at most |d^2 alpha/da^2| (da)^2 / 8 with da the table's
    /// opacity step between entries (<= 1/4095 for the TFs here): below 1e-7.
    pub fn ensure_tf(
        &mut self,
        gpu: &Gpu,
        tf: &TransferFunction,
        n: usize,
        corrected: Option<(f64, f64)>,
        style_nodes: Option<&[(f64, usize)]>,
    ) -> GpuResult<()> {
        let domain = tf.domain();
        let key = (
            tf.clone(),
            domain,
            n,
            corrected.map(|(h, u)| (h.to_bits(), u.to_bits())),
            style_nodes.map(|s| s.iter().map(|x| (x.0.to_bits(), x.1)).collect()),
        );
        if self.tf_key.as_ref() == Some(&key) {
            return Ok(());
        }
        let mut entries = tf.table(n, domain);
        if let Some(nodes) = style_nodes {
            // Style TFs: .r holds the entry's node coordinate (the
            // lecture's "node indices and opacities"), .gb unused.
            for (k, e) in entries.iter_mut().enumerate() {
                let v = domain.0 + (domain.1 - domain.0) * k as f64 / (n - 1).max(1) as f64;
                e[0] = crate::model::illustrate::node_coord(nodes, v) as f32;
                e[1] = 0.0;
                e[2] = 0.0;
            }
        }
        if let Some((h, unit)) = corrected {
            for e in &mut entries {
                e[3] = crate::tf::correct_opacity(e[3] as f64, h, unit) as f32;
            }
        }
        let table: Vec<f32> = entries.into_iter().flatten().collect();
        let bytes = f32_bytes(&table);
        match &self.tf {
            Some((buf, m)) if *m == n => buf.fill_from(&bytes)?,
            _ => {
                self.tf = Some((
                    Buffer::upload(
                        gpu,
                        "tf_table",
                        &bytes,
                        vk::BufferUsageFlags::STORAGE_BUFFER,
                    )?,
                    n,
                ))
            }
        }
        self.tf_key = Some(key);
        Ok(())
    }

    /// The pre-integrated table for segments of length `step` (world).
    pub fn ensure_preint(
        &mut self,
        gpu: &Gpu,
        tf: &TransferFunction,
        n: usize,
        step: f64,
        unit: f64,
    ) -> GpuResult<()> {
        let domain = tf.domain();
        let key = (tf.clone(), domain, n, step.to_bits(), unit.to_bits());
        if self.preint_key.as_ref() == Some(&key) {
            return Ok(());
        }
        // 32 sub-steps per segment: the table's own integration error is
        // O((1/32)^2) relative for smooth TFs (midpoint rule).
        let table: Vec<f32> = tf
            .preintegrated(n, domain, step, unit, 32)
            .into_iter()
            .flatten()
            .collect();
        self.preint = Some(Buffer::upload(
            gpu,
            "preintegration_table",
            &f32_bytes(&table),
            vk::BufferUsageFlags::STORAGE_BUFFER,
        )?);
        self.preint_key = Some(key);
        Ok(())
    }

    pub fn memory(&self) -> Vec<(String, u64)> {
        self.tf()
            .into_iter()
            .chain(self.preint())
            .chain(self.styles().into_iter().flat_map(|(a, b)| [a, b]))
            .map(|b| (b.name.clone(), b.size))
            .collect()
    }
}
