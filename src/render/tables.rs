//! The transfer function on the device: the 1D table (opacities corrected
//! for the step for DVR) and the pre-integrated table, rebuilt only when
//! what they depend on changes (`glsl/include/tf.glsl`).

use super::f32_bytes;
use crate::gpu::{Buffer, Gpu, GpuResult};
use crate::tf::TransferFunction;
use ash::vk;

type TfKey = (TransferFunction, (f64, f64), usize, Option<(u64, u64)>);
type PreintKey = (TransferFunction, (f64, f64), usize, u64, u64);

#[derive(Default)]
pub struct TfTables {
    tf: Option<(Buffer, usize)>,
    tf_key: Option<TfKey>,
    preint: Option<Buffer>,
    preint_key: Option<PreintKey>,
}

impl TfTables {
    pub fn tf(&self) -> Option<&Buffer> {
        self.tf.as_ref().map(|(b, _)| b)
    }

    pub fn preint(&self) -> Option<&Buffer> {
        self.preint.as_ref()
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
    ) -> GpuResult<()> {
        let domain = tf.domain();
        let key = (
            tf.clone(),
            domain,
            n,
            corrected.map(|(h, u)| (h.to_bits(), u.to_bits())),
        );
        if self.tf_key.as_ref() == Some(&key) {
            return Ok(());
        }
        let mut entries = tf.table(n, domain);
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
            .map(|b| (b.name.clone(), b.size))
            .collect()
    }
}
