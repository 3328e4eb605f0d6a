"""The seccomp filter of the policy's sandbox: the system calls a policy never needs, refused.

The filter is built with libseccomp, through its Python bindings: the official ones
(``import seccomp``, Debian's ``python3-seccomp`` for the system Python) where they are
importable, else ``pyseccomp`` (``pip install "mixed-traffic[sandbox]"``), a pure-Python
binding over the same C library with the same API that installs into a virtual
environment. libseccomp compiles the rules to the BPF program that ``bwrap --seccomp FD``
loads, and it refuses, on x86-64, the calls of the other ABIs (i386, x32) that a filter
written by hand tends to miss.

Every call below fails with ``EPERM``; ``clone3`` fails with ``ENOSYS``, so that the C
library falls back to ``clone``, whose flags the filter can read (a ``clone3`` keeps them
in memory a filter cannot see). Everything else is allowed: this is a deny list on top of
the namespaces, the dropped capabilities and the limits, not the whole defence.
"""

from __future__ import annotations

import errno
import functools
import os
import tempfile

DENIED = (
    # the filesystem: no mount of any kind (a nested tmpfs would hold memory outside every limit)
    "mount", "umount", "umount2", "pivot_root", "chroot", "mount_setattr", "move_mount", "open_tree",
    "fsopen", "fsconfig", "fsmount", "fspick", "open_by_handle_at", "name_to_handle_at",
    # namespaces: no new user namespace (the usual start of a kernel exploit), none joined
    "unshare", "setns",
    # other processes' memory and the kernel's
    "ptrace", "process_vm_readv", "process_vm_writev", "kcmp", "pidfd_getfd",
    "keyctl", "add_key", "request_key", "bpf", "perf_event_open", "userfaultfd", "fanotify_init",
    "io_uring_setup", "io_uring_enter", "io_uring_register",
    # memory outside RLIMIT_AS and the tmpfs sizes: anonymous files, System V shared memory
    "memfd_create", "memfd_secret", "shmget",
    # the machine's
    "kexec_load", "kexec_file_load", "init_module", "finit_module", "delete_module", "reboot",
    "swapon", "swapoff", "acct", "quotactl", "quotactl_fd", "syslog", "settimeofday", "clock_settime",
    "clock_adjtime", "adjtimex", "sethostname", "setdomainname", "iopl", "ioperm", "lookup_dcookie",
    "vhangup", "uselib", "nfsservctl",
)  # fmt: skip
NAMESPACE_FLAGS = {  # clone(2) flags that make a namespace
    "CLONE_NEWNS": 0x00020000,
    "CLONE_NEWCGROUP": 0x02000000,
    "CLONE_NEWUTS": 0x04000000,
    "CLONE_NEWIPC": 0x08000000,
    "CLONE_NEWUSER": 0x10000000,
    "CLONE_NEWPID": 0x20000000,
    "CLONE_NEWNET": 0x40000000,
}
TIOCSTI = 0x5412  # ioctl: type characters into a terminal's input
AF_VSOCK = 40  # sockets to the hypervisor, which no network namespace holds back


class FilterUnavailable(RuntimeError):
    """No libseccomp bindings here (or no libseccomp): the sandbox cannot load its filter."""


def _bindings():
    try:
        import seccomp  # libseccomp's own bindings
    except ImportError:
        try:
            import pyseccomp as seccomp
        except (ImportError, RuntimeError, OSError) as error:  # RuntimeError: the C library is missing
            raise FilterUnavailable(
                "the sandbox's seccomp filter needs libseccomp's Python bindings: "
                f'pip install "mixed-traffic[sandbox]" (pyseccomp), with libseccomp2 installed ({error})'
            ) from None
    return seccomp


@functools.cache
def filter_program() -> bytes:
    """The compiled BPF program (what ``bwrap --seccomp`` reads); raises :class:`FilterUnavailable`."""
    seccomp = _bindings()
    rules = seccomp.SyscallFilter(seccomp.ALLOW)
    for name in DENIED:
        try:
            rules.add_rule(seccomp.ERRNO(errno.EPERM), name)
        except (ValueError, OSError, RuntimeError):
            continue  # a call this libseccomp cannot name on this machine
    for flag in NAMESPACE_FLAGS.values():
        rules.add_rule(seccomp.ERRNO(errno.EPERM), "clone", seccomp.Arg(0, seccomp.MASKED_EQ, flag, flag))
    rules.add_rule(seccomp.ERRNO(errno.ENOSYS), "clone3")
    rules.add_rule(seccomp.ERRNO(errno.EPERM), "ioctl", seccomp.Arg(1, seccomp.MASKED_EQ, 0xFFFFFFFF, TIOCSTI))
    rules.add_rule(seccomp.ERRNO(errno.EAFNOSUPPORT), "socket", seccomp.Arg(0, seccomp.EQ, AF_VSOCK))
    with tempfile.TemporaryFile() as handle:
        rules.export_bpf(handle)
        handle.seek(0)
        return handle.read()


def filter_fd() -> int:
    """A pipe's read end holding the program, for ``bwrap --seccomp FD`` (the caller closes it)."""
    program = filter_program()
    read, write = os.pipe()
    try:
        os.write(write, program)  # a few hundred bytes: the pipe's buffer takes it all at once
    finally:
        os.close(write)
    return read
