name: arm
