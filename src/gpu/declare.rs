//! A pass step's resources declared once: each bound resource names its
//! binding and its access together, and both the descriptor writes
//! (`binds`, for `CachedSet::get`) and the frame graph's uses (`uses`,
//! for `Pass::step`) come from that one declaration.
//!
//! A binding the shader variant does not read still needs a descriptor:
//! lavapipe has no partially bound descriptor sets, so a set must be
//! complete. Such a binding is declared with `filler`, naming what fills
//! it (a resource the step reads anyway where one fits). A filler is
//! still declared as read: synchronization validation counts every
//! statically used binding as accessed, whatever the specialization
//! constants select. A resource is declared once per step even where it
//! fills several bindings.

use super::graph::{overwrites, uses, Res, Use};
use super::{Access, Bind, Buffer, Image};

#[derive(Default)]
pub struct Decl<'a> {
    pub binds: Vec<(&'static str, Bind<'a>)>,
    pub uses: Vec<Use<'a>>,
}

impl<'a> Decl<'a> {
    pub fn new() -> Self {
        Self::default()
    }

    /// Buffer `b` bound at `name`, accessed as `access` (contents kept).
    pub fn buffer(&mut self, name: &'static str, b: &'a Buffer, access: Access) -> &mut Self {
        self.binds.push((name, Bind::Buffer(b)));
        self.uses.push(uses(b, access));
        self
    }

    /// Buffer `b` bound at `name` and entirely overwritten as `access`.
    pub fn buffer_overwritten(
        &mut self,
        name: &'static str,
        b: &'a Buffer,
        access: Access,
    ) -> &mut Self {
        self.binds.push((name, Bind::Buffer(b)));
        self.uses.push(overwrites(b, access));
        self
    }

    /// Image `i` bound at `name` as a storage image, accessed as `access`.
    pub fn image(&mut self, name: &'static str, i: &'a Image, access: Access) -> &mut Self {
        self.binds.push((name, Bind::Image(i)));
        self.uses.push(uses(i, access));
        self
    }

    /// Image `i` bound at `name` and entirely overwritten as `access`.
    pub fn image_overwritten(
        &mut self,
        name: &'static str,
        i: &'a Image,
        access: Access,
    ) -> &mut Self {
        self.binds.push((name, Bind::Image(i)));
        self.uses.push(overwrites(i, access));
        self
    }

    /// A use without a binding of this set: an attachment, a transfer, or
    /// a resource of another set (the frame's, the volume's).
    pub fn uses(&mut self, u: Use<'a>) -> &mut Self {
        self.uses.push(u);
        self
    }

    /// Several such uses.
    pub fn uses_all(&mut self, u: impl IntoIterator<Item = Use<'a>>) -> &mut Self {
        self.uses.extend(u);
        self
    }

    /// Binding `name` filled with `b` only because the set must be
    /// complete: this variant's shader does not read it (see the module
    /// header); declared read as `access` unless the step already uses `b`.
    pub fn filler(&mut self, name: &'static str, b: &'a Buffer, access: Access) -> &mut Self {
        self.binds.push((name, Bind::Buffer(b)));
        if !self
            .uses
            .iter()
            .any(|u| matches!(u.res, Res::Buffer(x) if std::ptr::eq(x, b)))
        {
            self.uses.push(uses(b, access));
        }
        self
    }

    /// An image binding filled with `i` only because the set must be
    /// complete (as `filler`).
    pub fn filler_image(&mut self, name: &'static str, i: &'a Image, access: Access) -> &mut Self {
        self.binds.push((name, Bind::Image(i)));
        if !self
            .uses
            .iter()
            .any(|u| matches!(u.res, Res::Image(x) if std::ptr::eq(x, i)))
        {
            self.uses.push(uses(i, access));
        }
        self
    }
}
