import os
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parents[1]))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_nodes_"))
