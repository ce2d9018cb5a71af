"""The exit codes a DPA process gives that others act on, and what they mean."""

from __future__ import annotations

import errno

# A node could not write its output for want of space (a full disk, a file-size limit, a
# quota): sysexits' EX_CANTCREAT. A supervisor stops the run instead of restarting the node,
# which would fail the same way.
CANNOT_WRITE = 73
NO_SPACE_ERRNOS = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
