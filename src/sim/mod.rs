//! Plans meet a physics engine: the rapier2d world of a scenario ([`physics`]), open-loop
//! execution with contacts, clearances and deviations under the world's
//! [`Disturbances`] ([`execute`]), and closed-loop receding-horizon replanning ([`closed_loop`]).
//!
//! rapier2d is used only inside this module.

pub mod closed_loop;
pub mod execute;
pub mod physics;

pub use crate::world::disturbance::{DisturbanceError, Disturbances};
pub use execute::{Execution, execute_open_loop};
