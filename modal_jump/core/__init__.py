"""The papers' mathematics and the controllers: numpy, scipy, pinocchio.  Never rclpy."""
