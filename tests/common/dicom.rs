//! DICOM files the tests write (dicom-object), for the series reader.

use std::path::Path;

/// One DICOM slice the tests write (explicit VR little endian, 16 bits
/// allocated, 12 stored, signed, garbage in the 4 unused high bits so
/// masking and sign extension are exercised).
pub struct DcmSlice<'a> {
    pub series: &'a str,
    pub position: Option<[f64; 3]>,
    /// Row then column direction cosines (LPS).
    pub iop: [f64; 6],
    pub rescale: (f64, f64),
    pub instance: i32,
    pub cols: u16,
    pub rows: u16,
    pub values: Vec<i16>,
}

pub fn write_dcm(path: &Path, s: &DcmSlice) {
    use dicom_core::smallvec::SmallVec;
    use dicom_core::value::PrimitiveValue;
    use dicom_core::{dicom_value, DataElement, VR};
    use dicom_dictionary_std::{tags, uids};
    use dicom_object::{meta::FileMetaTableBuilder, InMemDicomObject};
    let ds =
        |v: &[f64]| PrimitiveValue::Strs(v.iter().map(|x| format!("{x}")).collect::<SmallVec<_>>());
    // Stored 12-bit two's complement, junk in bits 12..15.
    let px: Vec<u16> = s
        .values
        .iter()
        .enumerate()
        .map(|(n, &v)| ((v as u16) & 0x0FFF) | (((n as u16 * 7) & 0xF) << 12))
        .collect();
    let mut el = vec![
        DataElement::new(tags::SOP_CLASS_UID, VR::UI, uids::CT_IMAGE_STORAGE),
        DataElement::new(
            tags::SOP_INSTANCE_UID,
            VR::UI,
            format!("1.2.826.0.1.3680043.9.{}.{}", s.instance, s.series.len()),
        ),
        DataElement::new(tags::MODALITY, VR::CS, "CT"),
        DataElement::new(tags::SERIES_INSTANCE_UID, VR::UI, s.series),
        DataElement::new(tags::INSTANCE_NUMBER, VR::IS, format!("{}", s.instance)),
        DataElement::new(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&s.iop)),
        DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, dicom_value!(U16, 1)),
        DataElement::new(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2"),
        DataElement::new(tags::ROWS, VR::US, dicom_value!(U16, s.rows)),
        DataElement::new(tags::COLUMNS, VR::US, dicom_value!(U16, s.cols)),
        DataElement::new(tags::PIXEL_SPACING, VR::DS, ds(&[0.5, 0.7])),
        DataElement::new(tags::BITS_ALLOCATED, VR::US, dicom_value!(U16, 16)),
        DataElement::new(tags::BITS_STORED, VR::US, dicom_value!(U16, 12)),
        DataElement::new(tags::HIGH_BIT, VR::US, dicom_value!(U16, 11)),
        DataElement::new(tags::PIXEL_REPRESENTATION, VR::US, dicom_value!(U16, 1)),
        DataElement::new(tags::RESCALE_INTERCEPT, VR::DS, ds(&[s.rescale.1])),
        DataElement::new(tags::RESCALE_SLOPE, VR::DS, ds(&[s.rescale.0])),
        DataElement::new(
            tags::PIXEL_DATA,
            VR::OW,
            PrimitiveValue::U16(SmallVec::from_vec(px)),
        ),
    ];
    if let Some(p) = s.position {
        el.push(DataElement::new(
            tags::IMAGE_POSITION_PATIENT,
            VR::DS,
            ds(&p),
        ));
    }
    let obj = InMemDicomObject::from_element_iter(el);
    let file = obj
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap();
    file.write_to_file(path).unwrap();
}

/// The test series' stored value at (i, j, k): distinct per voxel, negative
/// and positive, within 12 bits signed.
pub fn dcm_value(i: usize, j: usize, k: usize) -> i16 {
    (i as i16) + 10 * (j as i16) + 100 * (k as i16) - 300
}

/// Writes slices k in `ks` of a 5 × 4 axial series (LPS: i → Left,
/// j → Posterior, slices 2.5 apart toward Superior) into `dir`, file names
/// in reverse order so sorting by name would be wrong.
pub fn write_series(dir: &Path, series: &str, ks: &[usize], rescale: impl Fn(usize) -> (f64, f64)) {
    std::fs::create_dir_all(dir).unwrap();
    for &k in ks {
        let values = (0..20).map(|n| dcm_value(n % 5, n / 5, k)).collect();
        write_dcm(
            &dir.join(format!("IM{:04}", 100 - k)),
            &DcmSlice {
                series,
                position: Some([-10.0, 20.0, 30.0 + 2.5 * k as f64]),
                iop: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                rescale: rescale(k),
                instance: k as i32 + 1,
                cols: 5,
                rows: 4,
                values,
            },
        );
    }
}
