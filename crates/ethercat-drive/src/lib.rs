//! ethercat-drive: drive a CiA 402 servo over EtherCAT.
#![cfg_attr(not(feature = "std"), no_std)]
