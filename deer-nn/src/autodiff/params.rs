//! A burn module's parameters as plain data: flat vectors (for [`super::Adam`] and Polyak
//! averaging) and named arrays in PyTorch's layout (for [`crate::weights`] files).
//!
//! Parameters are taken in the order burn visits them (a struct's fields in declaration
//! order, a `Vec`'s items in order), so a module's flat layout is fixed by its type and
//! sizes. Names are the field paths (`layers.0.weight`); a `Linear`'s weight is
//! transposed to PyTorch's `[out, in]`, as burn's own PyTorch adapter does.
//! Replacing values keeps each parameter's id and whether it takes gradients.

use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;
use burn::tensor::{Gradients, TensorData};
use deer_core::{Error, Result};

use crate::weights::{self, NamedTensor, ReadNamed, WeightsFile};

/// One parameter as the visitor found it.
struct Entry {
    path: String,
    shape: Vec<usize>,
    values: Vec<f32>,
    linear_weight: bool,
}

/// Where a visitor or mapper is in the module tree.
#[derive(Default)]
struct Place {
    path: Vec<String>,
    types: Vec<String>,
}

impl Place {
    fn enter(&mut self, name: &str, container: &str) {
        self.path.push(name.to_string());
        self.types.push(container.to_string());
    }

    fn exit(&mut self) {
        self.path.pop();
        self.types.pop();
    }

    fn name(&self) -> String {
        self.path.join(".")
    }

    /// Whether the parameter here is a `Linear`'s weight (the innermost struct entered
    /// is burn's `Linear` and the field is `weight`).
    fn is_linear_weight(&self, rank: usize) -> bool {
        rank == 2
            && self.path.last().map(String::as_str) == Some("weight")
            && self
                .types
                .iter()
                .rev()
                .find(|t| t.starts_with("Struct:") || t.starts_with("Enum:"))
                .map(String::as_str)
                == Some("Struct:Linear")
    }
}

/// Collects every float parameter's values, or (with `grads`) its gradient (zeros for a
/// parameter without one).
struct Collect<'g> {
    place: Place,
    grads: Option<&'g Gradients>,
    out: Vec<Entry>,
    error: Option<String>,
}

impl ModuleVisitor for Collect<'_> {
    fn enter_module(&mut self, name: &str, container_type: &str) {
        self.place.enter(name, container_type);
    }

    fn exit_module(&mut self, _: &str, _: &str) {
        self.place.exit();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value = param.val();
        let shape = value.dims().to_vec();
        let tensor = match self.grads {
            None => Some(value),
            Some(grads) => value.grad(grads),
        };
        let values = match tensor {
            Some(t) => match t.into_data().try_to_vec::<f32>() {
                Ok(v) => v,
                Err(e) => {
                    self.error
                        .get_or_insert(format!("parameter `{}`: {e:?}", self.place.name()));
                    Vec::new()
                }
            },
            None => vec![0.0; shape.iter().product()],
        };
        self.out.push(Entry {
            path: self.place.name(),
            linear_weight: self.place.is_linear_weight(shape.len()),
            shape,
            values,
        });
    }
}

fn collect<M: Module>(module: &M, grads: Option<&Gradients>) -> Result<Vec<Entry>> {
    let mut visitor = Collect {
        place: Place::default(),
        grads,
        out: Vec::new(),
        error: None,
    };
    module.visit(&mut visitor);
    match visitor.error {
        Some(e) => Err(Error::Other(format!("reading a module: {e}"))),
        None => Ok(visitor.out),
    }
}

/// Sets every float parameter from `source` (its name and shape, in burn's layout) into a
/// tensor on the parameter's own device, keeping its id and whether it takes gradients.
struct Replace<'a> {
    place: Place,
    source: &'a mut ReadNamed<'a>,
    error: Option<Error>,
}

impl ModuleMapper for Replace<'_> {
    fn enter_module(&mut self, name: &str, container_type: &str) {
        self.place.enter(name, container_type);
    }

    fn exit_module(&mut self, _: &str, _: &str) {
        self.place.exit();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if self.error.is_some() {
            return param;
        }
        let (id, old, mapper) = param.consume();
        let dims = old.dims();
        match (self.source)(&self.place.name(), &dims) {
            Ok(values) => {
                let fresh = Tensor::<D>::from_data(TensorData::new(values, dims), &old.device());
                let fresh = if old.is_require_grad() {
                    fresh.require_grad()
                } else {
                    fresh
                };
                Param::from_mapped_value(id, fresh, mapper)
            }
            Err(e) => {
                self.error = Some(e);
                Param::from_mapped_value(id, old, mapper)
            }
        }
    }
}

fn replace<'a, M: Module>(module: M, source: &'a mut ReadNamed<'a>) -> Result<M> {
    let mut mapper = Replace {
        place: Place::default(),
        source,
        error: None,
    };
    let module = module.map(&mut mapper);
    match mapper.error {
        Some(e) => Err(e),
        None => Ok(module),
    }
}

/// Every float parameter's values, one after the other (burn's layout).
pub fn flat_values<M: Module>(module: &M) -> Result<Vec<f32>> {
    Ok(concatenated(collect(module, None)?))
}

/// Every float parameter's gradient in `grads` (from `loss.backward()`), in the layout of
/// [`flat_values`]; zeros for a parameter that took none.
pub fn flat_gradients<M: Module>(module: &M, grads: &Gradients) -> Result<Vec<f32>> {
    Ok(concatenated(collect(module, Some(grads))?))
}

/// The entries' values one after another, copied slice by slice into one allocation (a
/// `flat_map(..).collect()` went element by element, a quarter of an IQL update's time).
fn concatenated(entries: Vec<Entry>) -> Vec<f32> {
    let mut flat = Vec::with_capacity(entries.iter().map(|e| e.values.len()).sum());
    for e in &entries {
        flat.extend_from_slice(&e.values);
    }
    flat
}

/// `module` with its parameters set from `flat` (the layout of [`flat_values`]).
pub fn set_flat<M: Module>(module: M, flat: &[f32]) -> Result<M> {
    let total = module.num_params();
    if flat.len() != total {
        return Err(Error::Other(format!(
            "setting a module of {total} parameters from {} values",
            flat.len()
        )));
    }
    let mut at = 0;
    replace(module, &mut |_, dims| {
        let n: usize = dims.iter().product();
        let values = flat[at..at + n].to_vec();
        at += n;
        Ok(values)
    })
}

/// Polyak averaging of a target network: `θ ← τ θ_online + (1 − τ) θ` (CleanRL's order),
/// for two modules of the same structure.
pub fn polyak<M: Module>(target: M, online: &M, tau: f32) -> Result<M> {
    let mut flat = flat_values(&target)?;
    let source = flat_values(online)?;
    if flat.len() != source.len() {
        return Err(Error::Other(format!(
            "Polyak averaging between modules of {} and {} parameters",
            flat.len(),
            source.len()
        )));
    }
    for (t, o) in flat.iter_mut().zip(&source) {
        *t = tau * o + (1.0 - tau) * *t;
    }
    set_flat(target, &flat)
}

/// `[rows, cols]` row-major values transposed.
fn transpose(values: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    (0..cols * rows)
        .map(|k| values[(k % rows) * cols + k / rows])
        .collect()
}

/// Every float parameter as PyTorch's `state_dict` would hold it: named by its field
/// path, a `Linear`'s weight transposed to `[out, in]`.
pub fn named<M: Module>(module: &M) -> Result<Vec<NamedTensor>> {
    Ok(collect(module, None)?
        .into_iter()
        .map(|e| {
            if e.linear_weight {
                let (rows, cols) = (e.shape[0], e.shape[1]);
                NamedTensor {
                    name: e.path,
                    shape: vec![cols, rows],
                    values: transpose(&e.values, rows, cols),
                }
            } else {
                NamedTensor {
                    name: e.path,
                    shape: e.shape,
                    values: e.values,
                }
            }
        })
        .collect())
}

/// The gradients in `grads` of `module`'s parameters, named and laid out as [`named`]
/// gives the parameters (zeros for one without a gradient): what a PyTorch fixture's
/// `p.grad` arrays are compared with.
///
/// # Errors
/// If a gradient cannot be read.
pub fn named_gradients<M: Module>(module: &M, grads: &Gradients) -> Result<Vec<NamedTensor>> {
    let flat = flat_gradients(module, grads)?;
    named(&set_flat(module.clone(), &flat)?)
}

/// `module` with every parameter set from the arrays `read` gives for the names and
/// PyTorch shapes of [`named`]; an error if one is missing or of another shape.
pub fn set_named<M: Module>(module: M, read: &mut ReadNamed<'_>) -> Result<M> {
    let linear: Vec<bool> = collect(&module, None)?
        .iter()
        .map(|e| e.linear_weight)
        .collect();
    let mut k = 0;
    replace(module, &mut |name, dims| {
        let is_linear = linear.get(k).copied().unwrap_or(false);
        k += 1;
        if is_linear {
            let (rows, cols) = (dims[0], dims[1]);
            Ok(transpose(&read(name, &[cols, rows])?, cols, rows))
        } else {
            read(name, dims)
        }
    })
}

/// The names of `module`'s parameters to which `grads` gives no gradient, or one that is
/// zero everywhere: a parameter the loss does not reach (a branch left out, a tensor
/// detached by mistake, one of burn's lazily initialised parameters frozen before its first
/// forward pass) never trains. A test of a module asserts this is empty after one
/// `loss.backward()`.
///
/// # Errors
/// If a gradient cannot be read.
pub fn without_gradient<M: Module>(module: &M, grads: &Gradients) -> Result<Vec<String>> {
    Ok(collect(module, Some(grads))?
        .into_iter()
        .filter(|e| e.values.iter().all(|&v| v == 0.0))
        .map(|e| e.path)
        .collect())
}

/// `module` with every float parameter drawn anew from `rng`, uniform in `±bound(name,
/// dims)` (burn's shape of the parameter), in the order burn visits them: a seeded
/// initialisation for any layer burn offers (`Conv1d`, `LayerNorm`, attention, …), whose own
/// `init` draws from burn's global generator. For PyTorch's default of a linear or
/// convolutional layer, `bound` is [`crate::init::linear_bound`] of the fan-in (a
/// `Conv1d` weight `[out, in, kernel]`: `in · kernel`; its bias: the same).
///
/// # Errors
/// If a parameter cannot be replaced.
pub fn draw_uniform<M: Module, R: rand::Rng + ?Sized>(
    module: M,
    rng: &mut R,
    bound: &mut dyn FnMut(&str, &[usize]) -> f32,
) -> Result<M> {
    replace(module, &mut |name, dims| {
        let b = bound(name, dims);
        let mut values = vec![0.0; dims.iter().product()];
        crate::init::fill_uniform(&mut values, &mut [], b, rng);
        Ok(values)
    })
}

/// Writes `module`'s parameters to `path` ([`crate::weights`]' format, tagged `format`).
pub fn save<M: Module>(module: &M, path: &Path, format: &str) -> Result<()> {
    weights::save(path, &named(module)?, format)
}

/// `module` with the parameters [`save`] wrote to `path` (tagged `format`); every
/// parameter must be there, in its shape.
pub fn load<M: Module>(module: M, path: &Path, format: &str) -> Result<M> {
    let file = WeightsFile::read(path, format, "module weights")?;
    set_named(module, &mut |name, shape| file.get(name, shape))
}
