import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_interfaces_"))
