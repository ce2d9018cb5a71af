"""The exit codes of a DPA node that its supervisor acts on: neither is restarted, since
starting the node again cannot help; `dpa up` stops the run at once (1 is a configuration
error or a crash, which a restart may get past)."""

from __future__ import annotations

import errno

UNUSABLE_FILE = 3  # a file the node goes on from cannot be used (dpa_runtime.state_file)
# No room for its output (a full disk, a file-size limit, a quota): sysexits' EX_CANTCREAT.
CANNOT_WRITE = 73
NOT_RESTARTED = (UNUSABLE_FILE, CANNOT_WRITE)
NO_SPACE_ERRNOS = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
