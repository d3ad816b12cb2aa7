//! Serde helper: non-finite floats (NaN, ±inf) are written as JSON `null` and `null` reads back as NaN.
//!
//! Use with `#[serde(with = "dlc_core::nan_null")]` on `f64`, `(f64, f64)`, `[T; 3]` and `[[T; 3]; 3]` fields.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A value with a JSON representation in which undefined numbers are `null`.
pub trait Nullable: Sized {
    /// The serialisable form (`Option<f64>` in place of every `f64`).
    type Repr: Serialize + DeserializeOwned;
    /// Converts to the serialisable form.
    fn to_repr(&self) -> Self::Repr;
    /// Converts back; `None` becomes NaN.
    fn from_repr(repr: Self::Repr) -> Self;
}

impl Nullable for f64 {
    type Repr = Option<f64>;
    fn to_repr(&self) -> Option<f64> {
        self.is_finite().then_some(*self)
    }
    fn from_repr(repr: Option<f64>) -> f64 {
        repr.unwrap_or(f64::NAN)
    }
}

impl<A: Nullable, B: Nullable> Nullable for (A, B) {
    type Repr = (A::Repr, B::Repr);
    fn to_repr(&self) -> Self::Repr {
        (self.0.to_repr(), self.1.to_repr())
    }
    fn from_repr(repr: Self::Repr) -> Self {
        (A::from_repr(repr.0), B::from_repr(repr.1))
    }
}

impl<T: Nullable> Nullable for [T; 3] {
    type Repr = [T::Repr; 3];
    fn to_repr(&self) -> Self::Repr {
        [self[0].to_repr(), self[1].to_repr(), self[2].to_repr()]
    }
    fn from_repr(repr: Self::Repr) -> Self {
        repr.map(T::from_repr)
    }
}

impl<T: Nullable> Nullable for [T; 4] {
    type Repr = [T::Repr; 4];
    fn to_repr(&self) -> Self::Repr {
        [self[0].to_repr(), self[1].to_repr(), self[2].to_repr(), self[3].to_repr()]
    }
    fn from_repr(repr: Self::Repr) -> Self {
        repr.map(T::from_repr)
    }
}

impl<T: Nullable> Nullable for Vec<T> {
    type Repr = Vec<T::Repr>;
    fn to_repr(&self) -> Self::Repr {
        self.iter().map(Nullable::to_repr).collect()
    }
    fn from_repr(repr: Self::Repr) -> Self {
        repr.into_iter().map(T::from_repr).collect()
    }
}

/// Serialises through [`Nullable::to_repr`].
pub fn serialize<T: Nullable, S: Serializer>(value: &T, serializer: S) -> Result<S::Ok, S::Error> {
    value.to_repr().serialize(serializer)
}

/// Deserialises through [`Nullable::from_repr`].
pub fn deserialize<'de, T: Nullable, D: Deserializer<'de>>(deserializer: D) -> Result<T, D::Error> {
    T::Repr::deserialize(deserializer).map(T::from_repr)
}
