//! The physical world, pure and time-free where it can be: the duct geometry ([`duct`]),
//! collision queries against it ([`collision`]) and the quadrotor's dynamics ([`dynamics`]).
//! Imports only [`crate::base`] (and parry3d): no env, learner or experiment type.

pub mod collision;
pub mod duct;
pub mod dynamics;
