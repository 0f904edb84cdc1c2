//! The throw-away Linux VM's assets: an uncompressed `vmlinux` (PVH entry) extracted from
//! the Debian kernel, and a busybox initramfs with the CAN and 9p modules.

use crate::cpio::Cpio;
use crate::{Error, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Kernel modules loaded by the VM's init, in load order (dependencies are resolved from
/// `modules.dep` and loaded by busybox `modprobe`). Built-in ones are skipped.
pub const MODULES: [&str; 19] = [
    "virtio_ring",
    "virtio",
    "virtio_pci_legacy_dev",
    "virtio_pci_modern_dev",
    "virtio_pci",
    "netfs",
    "fscache",
    "9pnet",
    "9pnet_virtio",
    "9p",
    "overlay",
    "virtio_net",
    "can",
    "can-raw",
    "can-bcm",
    "can-gw",
    "can-dev",
    "vcan",
    "kvaser_pci",
];

/// Paths of the prepared assets.
#[derive(Debug, Clone)]
pub struct VmAssets {
    /// Uncompressed kernel (ELF with a PVH note).
    pub kernel: PathBuf,
    /// initramfs (newc cpio, gzip-compressed when `gzip` exists).
    pub initrd: PathBuf,
    /// Kernel release, e.g. `6.1.0-58-amd64`.
    pub kernel_release: String,
}

/// Picks the newest `/boot/vmlinuz-<release>` that has `/lib/modules/<release>/modules.dep`.
pub fn find_kernel() -> Result<(PathBuf, String)> {
    let mut found: Vec<(String, PathBuf)> = Vec::new();
    let entries = fs::read_dir("/boot").map_err(Error::io("read /boot"))?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(rel) = name.strip_prefix("vmlinuz-")
            && Path::new("/lib/modules")
                .join(rel)
                .join("modules.dep")
                .exists()
        {
            found.push((rel.to_string(), e.path()));
        }
    }
    found.sort();
    found
        .pop()
        .map(|(r, p)| (p, r))
        .ok_or_else(|| Error::Missing {
            what: "kernel /boot/vmlinuz-* with modules".into(),
            hint: "apt-get install -y linux-image-amd64".into(),
        })
}

/// Extracts the uncompressed kernel from a bzImage whose payload is XZ (Debian): finds the
/// XZ magic and decompresses the first stream with `xz`, falling back to python3's lzma.
pub fn extract_vmlinux(bz_image: &Path, out: &Path) -> Result<()> {
    const XZ_MAGIC: [u8; 6] = [0xFD, 0x37, 0x7A, 0x58, 0x5A, 0x00];
    let data = fs::read(bz_image).map_err(Error::io(format!("read {}", bz_image.display())))?;
    let offsets: Vec<usize> = data
        .windows(6)
        .enumerate()
        .filter(|(_, w)| *w == XZ_MAGIC)
        .map(|(i, _)| i)
        .collect();
    if offsets.is_empty() {
        return Err(Error::Failed(format!(
            "{}: no XZ payload found",
            bz_image.display()
        )));
    }
    let tmp = out.with_extension("xz");
    for off in offsets {
        fs::write(&tmp, &data[off..]).map_err(Error::io(format!("write {}", tmp.display())))?;
        let decoded = decompress_xz(&tmp);
        if let Some(bytes) = decoded.filter(|b| b.starts_with(b"\x7fELF")) {
            let _ = fs::remove_file(&tmp);
            fs::write(out, bytes).map_err(Error::io(format!("write {}", out.display())))?;
            return Ok(());
        }
    }
    let _ = fs::remove_file(&tmp);
    Err(Error::Failed(format!(
        "{}: could not decompress the kernel (need xz or python3)",
        bz_image.display()
    )))
}

fn decompress_xz(file: &Path) -> Option<Vec<u8>> {
    let xz = Command::new("xz")
        .args(["-dc", "--single-stream", "-q"])
        .arg(file)
        .stderr(Stdio::null())
        .output()
        .ok();
    // xz exits 0 (or 2 for a warning about trailing garbage) with the data on stdout.
    if let Some(o) = xz
        && !o.stdout.is_empty()
    {
        return Some(o.stdout);
    }
    let script = "import lzma,sys\nd=lzma.LZMADecompressor()\nsys.stdout.buffer.write(d.decompress(open(sys.argv[1],'rb').read()))";
    let py = Command::new("python3")
        .args(["-c", script])
        .arg(file)
        .stderr(Stdio::null())
        .output()
        .ok()?;
    (!py.stdout.is_empty()).then_some(py.stdout)
}

fn module_name(path: &str) -> String {
    let file = path.rsplit('/').next().unwrap_or(path);
    file.trim_end_matches(".ko").replace('-', "_")
}

/// Resolves the dependency closure of `wanted` from `modules.dep` (names compare with `-`
/// and `_` equal); returns module paths relative to the modules dir. Built-ins are skipped.
pub fn module_closure(modules_dep: &str, wanted: &[&str]) -> BTreeSet<String> {
    let mut deps: BTreeMap<String, (String, Vec<String>)> = BTreeMap::new();
    for line in modules_dep.lines() {
        let Some((m, rest)) = line.split_once(':') else {
            continue;
        };
        deps.insert(
            module_name(m),
            (
                m.to_string(),
                rest.split_whitespace().map(str::to_string).collect(),
            ),
        );
    }
    let mut out = BTreeSet::new();
    let mut stack: Vec<String> = wanted.iter().map(|w| w.replace('-', "_")).collect();
    while let Some(name) = stack.pop() {
        if let Some((path, d)) = deps.get(&name)
            && out.insert(path.clone())
        {
            stack.extend(d.iter().map(|p| module_name(p)));
        }
    }
    out
}

/// The VM's `/init` (busybox sh). Kernel parameters `qt_run=<script>` (run in the chroot)
/// and `qt_rw=<dir>` (mounted read-write from the second 9p share) arrive as environment
/// variables. The script's exit status `N` leaves through isa-debug-exit: QEMU exits with
/// `2N+1`; an even QEMU status means "no result".
pub fn init_script() -> String {
    let modules = MODULES.join(" ");
    format!(
        r#"#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev 2>/dev/null
result() {{
    echo "init: exit status $1"
    printf "\\$(printf %03o "$1")" | dd of=/dev/port bs=1 seek=244 count=1 2>/dev/null
    poweroff -f
}}
for m in {modules}; do
    modprobe "$m" 2>/dev/null || grep -q "/$m.ko" /lib/modules/$(uname -r)/modules.builtin 2>/dev/null || echo "init: modprobe $m failed"
done
mkdir -p /host /ovl /newroot
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144,cache=loose host /host || result 120
mount -t tmpfs tmpfs /ovl
mkdir -p /ovl/up /ovl/work
mount -t overlay overlay -o lowerdir=/host,upperdir=/ovl/up,workdir=/ovl/work /newroot || result 121
mount -t proc proc /newroot/proc
mount -t sysfs sysfs /newroot/sys
mount -t devtmpfs devtmpfs /newroot/dev
# No tmpfs over /tmp: the project (and so the read-write target dir) may live under the
# host's /tmp (CI clones there); writes to /tmp land in the overlay's tmpfs anyway.
if [ -n "$qt_rw" ]; then
    mkdir -p "/newroot$qt_rw"
    mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 rw "/newroot$qt_rw" || result 122
fi
IP="chroot /newroot /usr/sbin/ip"
$IP link add dev vcan0 type vcan && $IP link set vcan0 up || result 123
for c in can0 can1; do
    if [ -e /sys/class/net/$c ]; then
        $IP link set $c type can bitrate 1000000 && $IP link set $c up || echo "init: $c setup failed"
    fi
done
# The host's loopback is 10.0.2.2 on the user-mode network: the boards' CAN hub and
# their launcher are there. The bridge joins vcan0 to the hub for the VM's whole life.
$IP link set lo up
$IP link set eth0 up && $IP addr add 10.0.2.15/24 dev eth0 || result 125
if [ -n "$qt_hub" ]; then
    # Its lines go to the console too (a bridge that fails says why there).
    (chroot /newroot "$qt_bridge" vcan0 "$qt_hub" 2>&1 | tee /bridge.log) &
    n=0
    until grep -qs "on the CAN hub" /bridge.log; do
        n=$((n + 1))
        [ $n -lt 200 ] || {{ cat /bridge.log; result 126; }}
        usleep 50000
    done
fi
export QEMU_TESTS_LAUNCHER="$qt_launcher"
echo "init: ready"
[ -n "$qt_run" ] || result 124
chroot /newroot /bin/sh "$qt_run"
result $?
"#
    )
}

/// Builds the initramfs: static busybox, `/init`, `/dev/console`, the module closure with
/// the `/lib/modules/<release>` layout and a `modules.dep` for busybox `modprobe`.
pub fn build_initramfs(release: &str, out: &Path) -> Result<()> {
    let busybox = ["/bin/busybox", "/usr/bin/busybox"]
        .into_iter()
        .map(Path::new)
        .find(|p| p.exists())
        .ok_or_else(|| Error::Missing {
            what: "busybox".into(),
            hint: "apt-get install -y busybox-static".into(),
        })?;
    let bb = fs::read(busybox).map_err(Error::io("read busybox"))?;
    let mdir = Path::new("/lib/modules").join(release);
    let dep =
        fs::read_to_string(mdir.join("modules.dep")).map_err(Error::io("read modules.dep"))?;
    let closure = module_closure(&dep, &MODULES);

    let mut c = Cpio::new();
    for d in [
        "bin",
        "dev",
        "proc",
        "sys",
        "tmp",
        "etc",
        "lib",
        "lib/modules",
    ] {
        c.dir(d);
    }
    c.char_dev("dev/console", 5, 1);
    c.file("bin/busybox", 0o755, &bb);
    c.symlink("bin/sh", "busybox");
    c.file("init", 0o755, init_script().as_bytes());
    let base = format!("lib/modules/{release}");
    let mut dirs = BTreeSet::new();
    for m in &closure {
        let mut p = Path::new(m).parent();
        while let Some(d) = p.filter(|d| !d.as_os_str().is_empty()) {
            dirs.insert(d.to_path_buf());
            p = d.parent();
        }
    }
    c.dir(&base);
    for d in &dirs {
        c.dir(&format!("{base}/{}", d.display()));
    }
    let mut dep_out = String::new();
    for line in dep.lines() {
        if let Some((m, _)) = line.split_once(':')
            && closure.contains(m)
        {
            dep_out.push_str(line);
            dep_out.push('\n');
        }
    }
    for m in &closure {
        let bytes = fs::read(mdir.join(m)).map_err(Error::io(format!("read module {m}")))?;
        c.file(&format!("{base}/{m}"), 0o644, &bytes);
    }
    c.file(&format!("{base}/modules.dep"), 0o644, dep_out.as_bytes());
    if let Ok(b) = fs::read(mdir.join("modules.builtin")) {
        c.file(&format!("{base}/modules.builtin"), 0o644, &b);
    }
    let archive = c.finish();
    let raw = out.with_extension("cpio");
    fs::write(&raw, &archive).map_err(Error::io(format!("write {}", raw.display())))?;
    // gzip when available (always on Debian); the kernel also takes an uncompressed cpio.
    let gz = Command::new("gzip")
        .args(["-1", "-n", "-c"])
        .arg(&raw)
        .output();
    match gz {
        Ok(o) if o.status.success() && !o.stdout.is_empty() => {
            fs::write(out, o.stdout).map_err(Error::io(format!("write {}", out.display())))?;
            let _ = fs::remove_file(&raw);
        }
        _ => fs::rename(&raw, out).map_err(Error::io(format!("rename to {}", out.display())))?,
    }
    Ok(())
}

/// Prepares (or reuses) the assets in `dir`. The kernel is extracted once per release;
/// the initramfs is rebuilt every time (about 0.2 s) so init changes always take effect.
pub fn prepare(dir: &Path) -> Result<VmAssets> {
    fs::create_dir_all(dir).map_err(Error::io(format!("create {}", dir.display())))?;
    let (bz, release) = find_kernel()?;
    let kernel = dir.join(format!("vmlinux-{release}"));
    if fs::metadata(&kernel).map(|m| m.len() == 0).unwrap_or(true) {
        extract_vmlinux(&bz, &kernel)?;
    }
    let initrd = dir.join("initramfs.cpio.gz");
    // Build to a temporary name first: concurrent readers never see a half-written file.
    let tmp = dir.join(format!("initramfs-{}.cpio.gz", std::process::id()));
    build_initramfs(&release, &tmp)?;
    fs::rename(&tmp, &initrd).map_err(Error::io("rename initramfs"))?;
    Ok(VmAssets {
        kernel,
        initrd,
        kernel_release: release,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_script_loads_every_module_and_reports_status() {
        let s = init_script();
        for m in MODULES {
            assert!(s.contains(m), "{m}");
        }
        assert!(s.contains("seek=244"), "isa-debug-exit port 0xf4");
        assert!(s.contains("qt_run"));
    }

    #[test]
    fn closure_follows_dependencies_and_normalises_names() {
        let dep = "kernel/net/can/can.ko:\nkernel/net/can/can-raw.ko: kernel/net/can/can.ko\nkernel/x/other.ko:\n";
        let c = module_closure(dep, &["can_raw"]);
        assert_eq!(
            c.into_iter().collect::<Vec<_>>(),
            vec!["kernel/net/can/can-raw.ko", "kernel/net/can/can.ko"]
        );
    }
}
