//! Universal Robots RTDE (Real-Time Data Exchange, TCP port 30004), client side: the wire
//! codec (also used by the simulator), the controller's variable table, a blocking client,
//! the register contract with our URScript program, and the interface of a controller stepped
//! in the driver's own process ([`link`]).

pub mod client;
pub mod link;
pub mod program;
pub mod protocol;
pub mod variables;

pub use client::{DataPackage, InputRecipe, OutputRecipe, RtdeClient, RtdeError};
pub use protocol::{
    ControllerVersion, Decoder, Packet, ProtocolError, RecipeField, TextMessage, ToClient,
    ToServer, Value, VarType, decode_values, encode, encode_values,
};

/// The RTDE port of a UR controller.
pub const RTDE_PORT: u16 = 30004;
