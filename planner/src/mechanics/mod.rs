//! The mechanics the planners evaluate: contact kinematics, contact forces, collisions
//! and the workspace, and their coupling over one interval.
//!
//! - [`contact`]: Montana's contact kinematics of a spherical fingertip on the object;
//! - [`forces`]: the minimal contact forces (the paper's LP, eq. 1; the SOCP of the exact
//!   cone);
//! - [`finger_load`]: the forces a finger's joints and tendons can exert, as limit rows
//!   of that LP (the paper's step 3);
//! - [`arm_branch`]: which PUMA IK branch the arm starts on, for the room it keeps along
//!   the object's path;
//! - [`collision`]: the collision model of hand, object, table and obstacles (parry3d)
//!   and the workspace condition (finger and arm IK);
//! - [`coordinated`]: the hand-arm realisation of section 5: palm and finger joints
//!   solved together for the fingertip poses rolling asks for;
//! - [`interval`]: one interval of the relative-velocity matrix V simulated: contact
//!   motion, object and palm poses, IK, collisions, forces at the end pose.

pub mod arm_branch;
pub mod collision;
pub mod contact;
pub mod coordinated;
pub mod finger_load;
pub mod forces;
pub mod interval;
