<?xml version="1.0"?>
<launch><node pkg="x" type="y"/></launch>
