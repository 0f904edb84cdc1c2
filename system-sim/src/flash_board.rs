//! A simulated board with a bootloader and a file-backed flash ([`SimFlashNode`]): the
//! node shell alone plus `bootloader::FirmwareReceiver`, rebooted from its flash file
//! at every reset, like a QEMU board restarted on the same flash file.

use std::path::{Path, PathBuf};

use bootloader::sim::{FileFlash, SIM_ERASE_SIZE, SimFlashError};
use bootloader::{
    BootDecision, BootMode, Config, FirmwareReceiver, IMAGE_INFO_LEN, ImageInfo, SlotManager,
    TrialDeadline,
};
use embedded_storage::nor_flash::ReadNorFlash;
use node_shell::{Application, Layer, Node, NodeConfig, ShellOnly};
use protocol::auth::{PublicKey, SealError, SigningKey};
use protocol::messages::{
    BulkResponse, BulkTarget, NackReason, NodeKind, NodeState, ParamError, ParamId, ParamValue,
};
use protocol::{BulkRequest, NodeId};
use virtual_can::{VirtualCan, VirtualFrame};

/// The simulated board's health deadline for a trial image, microseconds.
pub const SIM_TRIAL_DEADLINE_US: u64 = 1_000_000;
/// A healthy simulated image confirms itself after running this long, microseconds.
pub const SIM_CONFIRM_AFTER_US: u64 = 200_000;
/// A simulated image whose body starts with this never confirms itself (the
/// simulated CPU's stand-in for a firmware that hangs or fails its self-test).
pub const SIM_UNHEALTHY_MARKER: &[u8] = b"sim:unhealthy";
/// Bytes of each of the simulated board's two plan slots.
pub const PLAN_SLOT_LEN: usize = 4096;
/// Version of the simulated board's factory image.
pub const SIM_FACTORY_VERSION: [u8; 3] = [0, 1, 0];

/// Why the simulated board's hardware failed (the board halts on it).
#[derive(Debug, thiserror::Error)]
pub enum FlashBoardError {
    /// The flash file could not be opened or created.
    #[error("{}: {source}", path.display())]
    Open {
        /// The flash file.
        path: PathBuf,
        /// What the file system said.
        source: std::io::Error,
    },
    /// The slot manager failed on the flash.
    #[error("{0}")]
    Slots(bootloader::Error<SimFlashError>),
    /// Reading the flash failed.
    #[error("flash read: {0:?}")]
    Read(SimFlashError),
    /// Sealing the factory image failed.
    #[error(transparent)]
    Seal(#[from] SealError),
}

impl From<bootloader::Error<SimFlashError>> for FlashBoardError {
    fn from(e: bootloader::Error<SimFlashError>) -> Self {
        FlashBoardError::Slots(e)
    }
}

/// The application of the simulated bootloader board: the shell alone plus the
/// firmware receiver.
struct BootApp {
    shell: ShellOnly,
    rx: FirmwareReceiver<FileFlash>,
}

impl Layer for BootApp {
    type Inner = ShellOnly;
    fn inner(&self) -> &ShellOnly {
        &self.shell
    }
    fn inner_mut(&mut self) -> &mut ShellOnly {
        &mut self.shell
    }
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        match id {
            ParamId::UploadCounter(BulkTarget::Firmware) => {
                Ok(ParamValue::U32(self.rx.manager().firmware_counter()))
            }
            _ => self.shell.read_param(id),
        }
    }
    fn on_firmware_request(&mut self, request: &BulkRequest<'_>) -> Option<BulkResponse> {
        Some(self.rx.handle(request))
    }
    fn firmware_upload_open(&self) -> bool {
        self.rx.in_progress()
    }
    fn record_plan_counter(&mut self, counter: u32) -> Result<(), NackReason> {
        self.rx
            .manager_mut()
            .record_plan_counter(counter)
            .map_err(|_| NackReason::Storage)
    }
}

/// What the simulated board's last reset booted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SimBoot {
    /// Version announced (0.0.0 in the bootloader without an image).
    pub version: [u8; 3],
    /// How it booted; `None` when no image was valid (bootloader mode).
    pub mode: Option<BootMode>,
}

/// A running trial image: its deadline, when it booted, and whether it will confirm
/// itself.
#[derive(Clone, Copy, Debug)]
struct Trial {
    deadline: TrialDeadline,
    boot_us: u64,
    healthy: bool,
}

/// A simulated board with a bootloader and a file-backed flash: at every reset
/// (`Activate`, NMT `Reset`, or the trial deadline) the flash file is opened again
/// and [`SlotManager::boot_decision`] picks the image; the node then announces
/// that image's version. A trial image confirms itself after
/// [`SIM_CONFIRM_AFTER_US`] unless its body starts with [`SIM_UNHEALTHY_MARKER`];
/// one that has not confirmed by [`SIM_TRIAL_DEADLINE_US`] resets the board.
/// The last accepted plan upload counter is kept in the boot state and restored at
/// every reset. Each reset leaks the new node's two plan slots ([`PLAN_SLOT_LEN`]
/// bytes; the node borrows them for `'static`): fine for a simulation of a few
/// hundred resets.
pub struct SimFlashNode {
    path: PathBuf,
    sectors: usize,
    config: NodeConfig,
    port: VirtualCan,
    node: Option<Node<'static, BootApp, VirtualFrame>>,
    trial: Option<Trial>,
    /// Every boot so far, oldest first.
    pub boots: Vec<SimBoot>,
    /// The first error of the simulated hardware (the board halts on it).
    pub error: Option<FlashBoardError>,
}

impl SimFlashNode {
    /// A board `node_id` on `port` whose flash is the file `path` (created with
    /// room for `image_capacity` bytes per slot when missing). It trusts `key`.
    pub fn new(
        node_id: NodeId,
        port: VirtualCan,
        path: &Path,
        image_capacity: usize,
        key: PublicKey,
    ) -> Self {
        let per_slot = (image_capacity + 64).div_ceil(SIM_ERASE_SIZE).max(2);
        let mut config = NodeConfig::new(node_id, NodeKind::Bootloader).with_upload_key(key);
        config.version = [0, 0, 0];
        SimFlashNode {
            path: path.to_path_buf(),
            sectors: 2 + 2 * per_slot,
            config,
            port,
            node: None,
            trial: None,
            boots: Vec::new(),
            error: None,
        }
    }

    /// Its node id.
    pub fn node_id(&self) -> NodeId {
        self.config.node_id
    }

    fn manager(&self) -> Result<SlotManager<FileFlash>, FlashBoardError> {
        let flash =
            FileFlash::open(&self.path, self.sectors).map_err(|source| FlashBoardError::Open {
                path: self.path.clone(),
                source,
            })?;
        let config = Config {
            keys: self.config.upload_keys,
            node: self.config.node_id,
            max_trial_boots: 1,
        };
        Ok(SlotManager::open(flash, config)?)
    }

    /// Install a factory image of `version` (sealed with `key`, counter 1) as the
    /// confirmed one, as a production line would, and reset.
    pub fn provision(&mut self, version: [u8; 3], key: &SigningKey) -> Result<(), FlashBoardError> {
        self.node = None;
        let image = ImageInfo::build(version, b"factory image");
        let sealed =
            protocol::auth::seal(key, BulkTarget::Firmware, self.config.node_id, 1, &image)?;
        let mut m = self.manager()?;
        m.begin_image(sealed.len() as u32)?;
        m.write_chunk(0, &sealed)?;
        m.commit_image(protocol::crc::crc32(&sealed))?;
        m.boot_decision()?;
        Ok(m.confirm_healthy()?)
    }

    /// The boot state in the flash file (for tests).
    pub fn boot_state(&self) -> Result<bootloader::BootState, FlashBoardError> {
        Ok(self.manager()?.state())
    }

    /// A power-on reset: drop the node and its flash (closing the file), then boot
    /// from the file.
    fn reset(&mut self, now_us: u64) -> Result<(), FlashBoardError> {
        self.node = None;
        self.trial = None;
        let mut m = self.manager()?;
        let mut config = self.config;
        let mut boot = SimBoot {
            version: [0, 0, 0],
            mode: None,
        };
        if let BootDecision::Boot { slot, header, mode } = m.boot_decision()? {
            config.kind = NodeKind::ArcAxes;
            config.version = header.version;
            boot = SimBoot {
                version: header.version,
                mode: Some(mode),
            };
            if let BootMode::Trial { .. } = mode {
                let mut body = [0u8; 13];
                let at = m.layout().content_offset(slot) + IMAGE_INFO_LEN as u32;
                m.flash_mut()
                    .read(at, &mut body)
                    .map_err(FlashBoardError::Read)?;
                self.trial = Some(Trial {
                    deadline: TrialDeadline::new(now_us, SIM_TRIAL_DEADLINE_US),
                    boot_us: now_us,
                    healthy: !body.starts_with(SIM_UNHEALTHY_MARKER),
                });
            }
        }
        self.boots.push(boot);
        let (a, b) = (
            Box::leak(vec![0u8; PLAN_SLOT_LEN].into_boxed_slice()),
            Box::leak(vec![0u8; PLAN_SLOT_LEN].into_boxed_slice()),
        );
        let plan_counter = m.plan_counter();
        let app = BootApp {
            shell: ShellOnly::default(),
            rx: FirmwareReceiver::new(m),
        };
        let mut node = Node::new(config, app, a, b);
        node.restore_upload_counter(plan_counter);
        self.node = Some(node);
        Ok(())
    }

    /// Run the board once.
    pub fn poll(&mut self, now_us: u64) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.step(now_us) {
            self.error = Some(e);
        }
    }

    fn step(&mut self, now_us: u64) -> Result<(), FlashBoardError> {
        if self.node.is_none() {
            self.reset(now_us)?;
        }
        let Some(node) = self.node.as_mut() else {
            return Ok(());
        };
        node.poll(&mut self.port, now_us);
        let activate = node.app_mut().rx.take_activation();
        // NMT Reset: the shell re-initialises; the board resets for real.
        let nmt_reset = node.state() == NodeState::Initialising;
        if let Some(trial) = self.trial {
            if trial.healthy && now_us.saturating_sub(trial.boot_us) >= SIM_CONFIRM_AFTER_US {
                node.app_mut().rx.manager_mut().confirm_healthy()?;
                self.trial = None;
            } else if trial.deadline.expired(now_us) {
                return self.reset(now_us);
            }
        }
        if activate || nmt_reset {
            self.reset(now_us)?;
        }
        Ok(())
    }
}
